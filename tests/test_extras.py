"""primopt.extras.require: an optional package, or one line naming the extra that brings it."""

import json
import sys

import pytest

from primopt.errors import MissingExtraError, PrimoptError
from primopt.extras import require


def test_an_installed_module_is_returned():
    assert require("json", "robot", "nothing") is json
    assert require("os.path", "robot", "nothing") is sys.modules["os.path"]


def test_a_missing_module_names_the_extra_and_is_a_usage_error():
    with pytest.raises(MissingExtraError) as caught:
        require("primopt_no_such_module.sub", "robot", "replay needs MuJoCo")
    error = caught.value
    assert str(error) == 'replay needs MuJoCo: pip install "primopt[robot]"'
    assert isinstance(error, PrimoptError) and isinstance(error, ImportError)
    assert error.exit_code == 2 and error.extra == "robot"
    assert error.module == "primopt_no_such_module"
