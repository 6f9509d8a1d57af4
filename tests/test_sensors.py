"""Sensors: quantization, range, bias, noise, field mapping and reproducibility."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from firmware_py.core.errors import ConfigError
from firmware_py.core.signals import Measurements
from plant_emulator.physics.model import PlantTruth
from plant_emulator.physics.sensors import ChannelParams, SensorParams, measure, read_channel

DEFAULT = SensorParams()
IDEAL = SensorParams.ideal()
CHANNELS = ("sprung_accel_mps2", "roll_rad", "spool_position_m", "pressure_drop_pa", "stroke_m")
EXPECTED_SCALES = {  # (resolution, full scale): the CAN signal definitions
    "sprung_accel_mps2": (0.01, 320.0),
    "roll_rad": (2e-5, 0.6),
    "spool_position_m": (1e-6, 0.012),
    "pressure_drop_pa": (1e3, 30e6),
    "stroke_m": (5e-6, 0.15),
}


def _truth(**values: float) -> PlantTruth:
    base = dict.fromkeys(PlantTruth._fields, 0.0)
    base["is_endstop_engaged"] = False
    base["endstop_hits"] = 0
    base.update(values)
    return PlantTruth(**base)


@pytest.mark.parametrize("name", CHANNELS)
def test_default_resolutions_and_ranges(name):
    ch = getattr(DEFAULT, name)
    assert (ch.resolution, ch.full_scale) == EXPECTED_SCALES[name]


@pytest.mark.parametrize("name", CHANNELS)
@settings(deadline=None, max_examples=100)
@given(fraction=st.floats(-1.0, 1.0))
def test_quantized_to_the_resolution_inside_the_range(name, fraction):
    ch = getattr(IDEAL, name)
    value = fraction * ch.full_scale
    reading = read_channel(value, 0.0, ch)
    steps = reading / ch.resolution
    assert steps == pytest.approx(round(steps), abs=1e-6)  # a whole number of steps
    assert abs(reading - value) <= 0.5 * ch.resolution * (1 + 1e-9)  # the nearest step
    assert abs(reading) <= ch.full_scale


def test_quantization_steps_by_hand():
    ch = IDEAL.sprung_accel_mps2  # 0.01 m/s^2
    assert read_channel(0.0049, 0.0, ch) == 0.0
    assert read_channel(0.0051, 0.0, ch) == pytest.approx(0.01)
    assert read_channel(-0.0151, 0.0, ch) == pytest.approx(-0.02)
    assert read_channel(1.2345, 0.0, ch) == pytest.approx(1.23)


@pytest.mark.parametrize("name", CHANNELS)
@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_clamps_at_the_range(name, sign):
    ch = getattr(IDEAL, name)
    for value in (1.5 * ch.full_scale, 1e3 * ch.full_scale, math.inf):
        assert read_channel(sign * value, 0.0, ch) == pytest.approx(sign * ch.full_scale)


def test_range_not_a_multiple_of_resolution_stays_inside():
    ch = ChannelParams(noise_std=0.0, resolution=0.3, full_scale=1.0)
    assert read_channel(5.0, 0.0, ch) == pytest.approx(0.9)
    assert read_channel(-5.0, 0.0, ch) == pytest.approx(-0.9)
    assert read_channel(math.nan, 0.0, ch) == 0.0


def test_bias_and_noise_enter_before_quantization():
    ch = ChannelParams(noise_std=0.01, resolution=0.001, full_scale=10.0, bias=0.2)
    assert read_channel(1.0, 0.0, ch) == pytest.approx(1.2)
    assert read_channel(1.0, 2.0, ch) == pytest.approx(1.22)


def test_measure_maps_each_truth_field_to_its_measurement():
    truth = _truth(a_s_mps2=1.23, theta_s_rad=0.0123, x_v_m=0.004321, P_L_pa=2.5e6,
                   stroke_m=-0.0421, a_h_mps2=99.0, x_s_m=7.0)  # fmt: skip
    m = measure(truth, np.random.default_rng(0), IDEAL)
    assert isinstance(m, Measurements)
    assert m.sprung_accel_mps2 == pytest.approx(1.23)
    assert m.roll_rad == pytest.approx(0.01230)
    assert m.spool_position_m == pytest.approx(0.004321)
    assert m.pressure_drop_pa == pytest.approx(2.5e6)
    assert m.stroke_m == pytest.approx(-0.0421)


def test_reproducible_from_the_generator():
    truth = _truth(a_s_mps2=0.5, theta_s_rad=0.01, x_v_m=0.001, P_L_pa=1e6, stroke_m=0.01)
    a = [measure(truth, rng, DEFAULT) for rng in [np.random.default_rng(42)] for _ in range(20)]
    b = [measure(truth, rng, DEFAULT) for rng in [np.random.default_rng(42)] for _ in range(20)]
    c = [measure(truth, rng, DEFAULT) for rng in [np.random.default_rng(43)] for _ in range(20)]
    assert a == b
    assert a != c


def test_noise_has_the_configured_spread():
    ch = ChannelParams(noise_std=0.05, resolution=0.002, full_scale=40.0)
    params = SensorParams(sprung_accel_mps2=ch)
    rng = np.random.default_rng(7)
    truth = _truth(a_s_mps2=1.0)
    readings = np.array([measure(truth, rng, params).sprung_accel_mps2 for _ in range(4000)])
    assert readings.mean() == pytest.approx(1.0, abs=0.005)
    assert readings.std() == pytest.approx(0.05, rel=0.06)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"noise_std": -1.0, "resolution": 1.0, "full_scale": 2.0}, "noise_std"),
        ({"noise_std": 0.0, "resolution": 0.0, "full_scale": 2.0}, "resolution"),
        ({"noise_std": 0.0, "resolution": 1.0, "full_scale": math.inf}, "full_scale"),
        ({"noise_std": 0.0, "resolution": 3.0, "full_scale": 2.0}, "resolution"),
        ({"noise_std": 0.0, "resolution": 1.0, "full_scale": 2.0, "bias": math.nan}, "bias"),
    ],
)
def test_bad_channel_parameters_name_the_field(kwargs, field):
    with pytest.raises(ConfigError, match=field):
        ChannelParams(**kwargs)
