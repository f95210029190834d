"""primopt.recorded: the recorded arm's joints, the names every reader of recorded files uses."""

from __future__ import annotations

import numpy as np

from primopt.human.model import JOINTS as MODEL_JOINTS
from primopt.recorded import JOINTS, RECORDED_HUMAN_MODEL


def test_six_named_joints_on_unit_axes_that_the_human_model_builds() -> None:
    names = [name for name, _ in JOINTS]
    assert len(names) == 6 == len(set(names))
    axes = np.array([axis for _, axis in JOINTS])
    np.testing.assert_array_equal(np.abs(axes).sum(axis=1), np.ones(6))  # one unit axis each
    assert [name for name, *_ in MODEL_JOINTS] == names
    assert RECORDED_HUMAN_MODEL == "human_ue_adl"  # the model_name written in recorded files
