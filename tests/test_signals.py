"""primopt.human.signals.lowpass against references that share no code with SciPy's filter."""

import math

import numpy as np
import pytest

from primopt.errors import InputError
from primopt.human.signals import lowpass


def _butterworth_gain(f: float, rate: float, cutoff: float) -> float:
    """|H|^2 of the bilinear 2nd-order Butterworth (cut-off pre-warped): run forward+backward."""
    ratio = math.tan(math.pi * f / rate) / math.tan(math.pi * cutoff / rate)
    return 1.0 / (1.0 + ratio**4)


def _direct_form_filtfilt(x: np.ndarray, rate: float, cutoff: float) -> np.ndarray:
    """The 2nd-order Butterworth by hand (bilinear transform), a per-sample direct-form II
    transposed biquad started in the steady state of the first sample, run forward and
    backward over the signal padded by odd reflection of 9 frames (the former home-made
    lowpass, kept here as the reference)."""
    w = math.tan(math.pi * cutoff / rate)
    k = 1.0 + math.sqrt(2.0) * w + w * w
    b = np.array([w * w, 2.0 * w * w, w * w]) / k
    a = np.array([1.0, 2.0 * (w * w - 1.0) / k, (1.0 - math.sqrt(2.0) * w + w * w) / k])
    pad = min(9, x.shape[0] - 1)
    y = np.concatenate([2 * x[:1] - x[pad:0:-1], x, 2 * x[-1:] - x[-2 : -pad - 2 : -1]])
    for _ in range(2):
        out = np.empty_like(y)
        gain = b.sum() / a.sum()
        z1, z2 = (gain - b[0]) * y[0], (b[2] - a[2] * gain) * y[0]
        for n in range(y.shape[0]):
            out[n] = b[0] * y[n] + z1
            z1 = b[1] * y[n] - a[1] * out[n] + z2
            z2 = b[2] * y[n] - a[2] * out[n]
        y = out[::-1]
    return y[pad : pad + x.shape[0]]


@pytest.mark.parametrize("f", [1.0, 5.0, 10.0, 15.0, 25.0])
def test_a_sine_keeps_its_phase_and_loses_the_butterworth_gain(f):
    rate, cutoff = 100.0, 10.0
    t = np.arange(4000) / rate
    y = lowpass(np.sin(2 * np.pi * f * t), rate, cutoff)
    middle = slice(1000, 3000)  # far from the ends: the steady state
    expected = _butterworth_gain(f, rate, cutoff) * np.sin(2 * np.pi * f * t[middle])
    np.testing.assert_allclose(y[middle], expected, atol=1e-6)


def test_the_same_as_a_direct_form_filter_run_by_hand():
    x = np.cumsum(np.random.default_rng(0).normal(size=(250, 3)), axis=0)
    np.testing.assert_allclose(lowpass(x, 100.0), _direct_form_filtfilt(x, 100.0, 10.0), atol=1e-9)
    short = x[:6]  # shorter than the 9-frame padding
    np.testing.assert_allclose(lowpass(short, 100.0), _direct_form_filtfilt(short, 100.0, 10.0))


def test_a_constant_passes_unchanged():
    still = np.tile([0.3, -1.2, 0.05], (50, 1))
    np.testing.assert_allclose(lowpass(still, 100.0), still, atol=1e-12)


@pytest.mark.parametrize("cutoff", [0.0, -1.0, 50.0, 70.0])
def test_a_cutoff_outside_the_band_is_an_input_error(cutoff):
    with pytest.raises(InputError, match="cutoff"):
        lowpass(np.zeros((20, 3)), 100.0, cutoff)
