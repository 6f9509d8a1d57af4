"""The estimator: bounded drift under accelerometer bias, and what it gives up for it."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from firmware_py.core.errors import ConfigError
from firmware_py.core.estimator import Estimator, EstimatorParams
from firmware_py.core.signals import Measurements
from firmware_py.runtime.timing import CONTROL_PERIOD_S

DT = CONTROL_PERIOD_S  # one control cycle


def _meas(accel: float, stroke: float = 0.0, roll: float = 0.0) -> Measurements:
    return Measurements(accel, roll, 0.0, 0.0, stroke)


def _run(accel: np.ndarray, stroke: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    est = Estimator()
    pos = np.empty(accel.size)
    vel = np.empty(accel.size)
    for i, a in enumerate(accel):
        e = est.step(_meas(float(a), 0.0 if stroke is None else float(stroke[i])), DT)
        pos[i], vel[i] = e.seat_position_m, e.seat_velocity_mps
    return pos, vel


@settings(max_examples=6, deadline=None)
@given(bias=st.floats(-0.5, 0.5))
def test_biased_accelerometer_does_not_run_away(bias: float) -> None:
    """60 s of a constant bias: a bare double integrator would be at bias*60^2/2 (up to 900 m)."""
    pos, vel = _run(np.full(60_000, bias))
    # the chain is a 3rd-order high pass: the transient peaks, then decays to zero
    assert np.max(np.abs(pos)) <= abs(bias) * 1.0 + 1e-12  # peak of the transient: < bias*1 s^2
    assert abs(pos[-1]) < 0.02 * abs(bias) + 1e-12
    assert abs(vel[-1]) < 0.02 * abs(bias) + 1e-12


def test_bias_bound_is_not_vacuous() -> None:
    """The same bias through a plain double integrator breaks the bound above by far."""
    v = np.cumsum(np.full(60_000, 0.1)) * DT
    p = np.cumsum(v) * DT
    assert p[-1] > 100 * 0.1


def _gain(freq_hz: float) -> float:
    t = np.arange(0, 40.0, DT)
    w = 2 * math.pi * freq_hz
    true_pos = 0.01 * np.sin(w * t)
    pos, _ = _run(-w * w * true_pos)
    late = t > 20.0
    return float(np.std(pos[late]) / np.std(true_pos[late]))


@pytest.mark.parametrize(("freq_hz", "low", "high"), [(1.0, 0.95, 1.06), (4.0, 0.99, 1.01)])
def test_motion_in_band_is_kept(freq_hz: float, low: float, high: float) -> None:
    assert low <= _gain(freq_hz) <= high


def test_what_is_given_up_below_the_corner() -> None:
    """0.05 Hz motion (a third of the 0.15 Hz corner) is mostly not seen."""
    assert _gain(0.05) < 0.1


def test_seat_position_adds_the_measured_stroke() -> None:
    stroke = np.full(2000, 0.03)
    pos, vel = _run(np.zeros(2000), stroke)
    assert pos[-1] == pytest.approx(0.03)
    assert vel[-1] == pytest.approx(0.0, abs=1e-9)


def test_stroke_rate_follows_a_ramp() -> None:
    est = Estimator()
    e = None
    for i in range(500):
        e = est.step(_meas(0.0, stroke=0.1 * i * DT), DT)  # 0.1 m/s
    assert e is not None and e.stroke_rate_mps == pytest.approx(0.1, rel=1e-3)


def test_params_validation() -> None:
    with pytest.raises(ConfigError, match="highpass_hz"):
        EstimatorParams(highpass_hz=0.0)
