"""ISO 2631-1 Wk weighting, digital filter and metrics (firmware_py/fieldlog/comfort.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.signal as ss
from hypothesis import given, settings
from hypothesis import strategies as st

from firmware_py.core.errors import ConfigError
from firmware_py.fieldlog.comfort import (
    COMFORT_BAND_LABELS,
    ComfortAccumulator,
    WkFilter,
    a8,
    comfort_band,
    ride_figures,
    vdv,
    weighted_rms,
    wk_biquads,
    wk_filter,
    wk_weighting,
)

FS = 1000.0


# --- analog definition -----------------------------------------------------------------------

@pytest.mark.parametrize(
    ("band", "expected"),
    [(0, 0.4825), (8, 1.054), (12, 0.7743)],  # ISO 8041 check values at 10^(n/10) Hz
)
def test_wk_check_values_iso8041(band: int, expected: float) -> None:
    f = 10.0 ** (band / 10.0)
    assert wk_weighting(f) == pytest.approx(expected, rel=5e-3)


def test_wk_peak_is_near_6_3_hz_and_is_1_054() -> None:
    f = np.geomspace(2.0, 20.0, 4001)
    w = np.array([wk_weighting(v) for v in f])
    assert f[np.argmax(w)] == pytest.approx(6.3, rel=0.08)
    assert w.max() == pytest.approx(1.054, rel=5e-3)


def test_wk_step_is_not_scaled_to_unit_dc_gain() -> None:
    # with the step wrongly scaled to DC gain 1 these would be doubled
    assert wk_weighting(0.5) == pytest.approx(0.418, rel=5e-3)
    assert wk_weighting(1.0) < 0.5


def test_wk_matches_polynomial_product_evaluated_by_scipy() -> None:
    w1, w2, w3, w4 = (2 * math.pi * f for f in (0.4, 100.0, 12.5, 12.5))
    w5, w6 = 2 * math.pi * 2.37, 2 * math.pi * 3.35
    q = 1 / math.sqrt(2)
    num = np.polymul(np.polymul([1, 0, 0], [w2**2]),
                     np.polymul([1 / w3, 1], [1, w5 / 0.91, w5**2]))
    den = np.polymul(np.polymul([1, w1 / q, w1**2], [1, w2 / q, w2**2]),
                     np.polymul([1 / w4**2, 1 / (0.63 * w4), 1], [1, w6 / 0.91, w6**2]))
    f = np.geomspace(0.1, 400.0, 60)
    _, h = ss.freqs(num, den, worN=2 * np.pi * f)
    ours = np.array([wk_weighting(v) for v in f])
    np.testing.assert_allclose(ours, np.abs(h), rtol=1e-10)


def test_wk_weighting_rejects_negative_or_nan_frequency() -> None:
    with pytest.raises(ConfigError, match=r"^f_hz:"):
        wk_weighting(-1.0)
    with pytest.raises(ConfigError, match=r"^f_hz:"):
        wk_weighting(float("nan"))


# --- digital filter --------------------------------------------------------------------------

def _steady_gain(f_hz: float, fs_hz: float = FS) -> float:
    """Amplitude ratio of the digital filter on a sine, after the start-up transient."""
    settle_s = 15.0
    periods = max(4, math.ceil(10.0 * f_hz))
    n_settle = int(settle_s * fs_hz)
    t = np.arange(n_settle + int(round(periods / f_hz * fs_hz))) / fs_hz
    y = wk_filter(np.sin(2 * np.pi * f_hz * t), fs_hz)[n_settle:]
    tt = t[n_settle:]
    basis = np.column_stack([np.sin(2 * np.pi * f_hz * tt), np.cos(2 * np.pi * f_hz * tt)])
    coef, *_ = np.linalg.lstsq(basis, y, rcond=None)
    return float(np.hypot(*coef))


@pytest.mark.parametrize("f_hz", [0.5, 1.0, 4.0, 6.3, 16.0, 40.0])
def test_digital_gain_on_sines_matches_analog_within_2_percent(f_hz: float) -> None:
    assert _steady_gain(f_hz) == pytest.approx(wk_weighting(f_hz), rel=0.02)


@pytest.mark.parametrize("fs_hz", [500.0, 1000.0, 2000.0])
def test_sos_equals_scipy_bilinear_with_prewarp(fs_hz: float) -> None:
    sos = wk_biquads(fs_hz)
    w = [2 * math.pi * f for f in (0.4, 100.0, 12.5, 2.37, 3.35)]
    q = 1 / math.sqrt(2)
    analog = [
        ([1, 0, 0], [1, w[0] / q, w[0] ** 2], 0.4),
        ([0, 0, w[1] ** 2], [1, w[1] / q, w[1] ** 2], 100.0),
        ([0, 1 / w[2], 1], [1 / w[2] ** 2, 1 / (0.63 * w[2]), 1], 12.5),
        ([1, w[3] / 0.91, w[3] ** 2], [1, w[4] / 0.91, w[4] ** 2], math.sqrt(2.37 * 3.35)),
    ]
    for row, (b, a, f0) in zip(sos, analog, strict=True):
        w0 = 2 * math.pi * f0
        fs_warped = w0 / math.tan(w0 / (2 * fs_hz)) / 2  # scipy maps s = 2 fs (z-1)/(z+1)
        bz, az = ss.bilinear(b, a, fs=fs_warped)
        np.testing.assert_allclose(row, np.concatenate([bz / az[0], az / az[0]]), atol=1e-12)


def test_frequency_response_over_band_at_1khz_within_1_5_percent() -> None:
    f = np.geomspace(0.5, 80.0, 200)
    _, h = ss.sosfreqz(wk_biquads(FS), worN=f, fs=FS)
    analog = np.array([wk_weighting(v) for v in f])
    assert np.max(np.abs(np.abs(h) / analog - 1)) < 0.015


def test_filter_equals_scipy_sosfilt() -> None:
    x = np.random.default_rng(3).normal(size=20_011)
    filt = WkFilter(FS)
    y = filt.process(x)
    y_ref, _ = ss.sosfilt(filt.sos, x, zi=np.zeros((4, 2)))
    np.testing.assert_allclose(y, y_ref, rtol=0, atol=1e-11)


@settings(max_examples=25, deadline=None)
@given(st.lists(st.integers(min_value=0, max_value=700), min_size=1, max_size=20))
def test_streaming_in_chunks_equals_one_shot(chunks: list[int]) -> None:
    x = np.random.default_rng(7).normal(size=sum(chunks))
    one_shot = wk_filter(x, FS)
    filt = WkFilter(FS)
    edges = np.cumsum([0, *chunks])
    streamed = np.concatenate([filt.process(x[a:b]) for a, b in zip(edges[:-1], edges[1:],
                                                                        strict=True)])
    np.testing.assert_allclose(streamed, one_shot, rtol=0, atol=1e-11)


def test_filter_rejects_low_sample_rate_and_bad_input() -> None:
    with pytest.raises(ConfigError, match=r"^fs_hz:"):
        WkFilter(200.0)
    filt = WkFilter(FS)
    with pytest.raises(ConfigError, match=r"^x:"):
        filt.process(np.array([0.0, np.nan]))
    with pytest.raises(ConfigError, match=r"^x:"):
        filt.process(np.zeros((2, 3)))
    with pytest.raises(ConfigError, match=r"^signal:"):
        wk_filter(np.array([np.inf]), FS)


# --- metrics ---------------------------------------------------------------------------------

def test_vdv_of_constant_amplitude_sine_by_hand() -> None:
    a, f, T = 1.7, 5.0, 12.0  # integer number of periods
    t = np.arange(int(T * FS)) / FS
    x = a * np.sin(2 * np.pi * f * t)
    # integral of sin^4 over whole periods is 3T/8
    assert vdv(x, FS) == pytest.approx(a * (3 * T / 8) ** 0.25, rel=1e-9)


def test_vdv_grows_as_fourth_root_of_duration_while_rms_does_not() -> None:
    t = np.arange(4000) / FS
    x = np.sin(2 * np.pi * 4.0 * t)
    x4 = np.tile(x, 4)
    assert vdv(x4, FS) == pytest.approx(4 ** 0.25 * vdv(x, FS), rel=1e-12)  # not a mean
    assert weighted_rms(x4) == pytest.approx(weighted_rms(x), rel=1e-12)


@pytest.mark.parametrize("f_hz", [1.0, 6.3, 16.0])
def test_a_w_of_sine_is_amplitude_over_root2_times_wk(f_hz: float) -> None:
    a = 0.8
    t = np.arange(int(30.0 * FS)) / FS
    a_wk = wk_filter(a * np.sin(2 * np.pi * f_hz * t), FS)[int(10.0 * FS):]  # 20 s steady
    assert weighted_rms(a_wk) == pytest.approx(a / math.sqrt(2) * wk_weighting(f_hz), rel=0.02)


def test_ride_figures_judge_the_late_part_of_whole_filtered_signals() -> None:
    rng = np.random.default_rng(7)
    floor = rng.normal(size=6000)
    seat = 0.3 * floor + 0.05 * rng.normal(size=6000)
    late = slice(1000, None)
    got = ride_figures(seat, floor, FS, late)
    seat_w, floor_w = wk_filter(seat, FS)[late], wk_filter(floor, FS)[late]
    assert got["seat_aw_mps2"] == weighted_rms(seat_w)
    assert got["floor_aw_mps2"] == weighted_rms(floor_w)
    assert got["seat_vdv"] == vdv(seat_w, FS)
    assert got["seat_percent"] == pytest.approx(100 * weighted_rms(seat_w) / weighted_rms(floor_w))
    assert got["seat_a8_mps2"] == a8(weighted_rms(seat_w), 5.0)
    # a boolean mask selects the same as the slice
    mask = np.arange(6000) >= 1000
    assert ride_figures(seat, floor, FS, mask) == got
    # filtered whole, not from the cut: the first second is the filter's start from rest
    assert got["seat_aw_mps2"] != weighted_rms(wk_filter(seat[1000:], FS))
    assert math.isnan(ride_figures(seat, np.zeros(6000), FS, late)["seat_percent"])


def test_a8() -> None:
    assert a8(0.5, 8 * 3600.0) == pytest.approx(0.5)
    assert a8(1.0, 2 * 3600.0) == pytest.approx(0.5)
    assert a8(1.0, 0.0) == 0.0
    with pytest.raises(ConfigError, match=r"^duration_s:"):
        a8(1.0, -1.0)
    with pytest.raises(ConfigError, match=r"^a_w:"):
        a8(float("nan"), 1.0)


@pytest.mark.parametrize(
    ("a_w", "label"),
    [(0.0, "not uncomfortable"), (0.3, "not uncomfortable"), (0.315, "a little uncomfortable"),
     (0.45, "a little uncomfortable"), (0.75, "fairly uncomfortable"),
     (1.2, "uncomfortable"), (2.0, "very uncomfortable"), (3.0, "extremely uncomfortable")],
)
def test_comfort_band(a_w: float, label: str) -> None:
    assert comfort_band(a_w) == label


def test_comfort_band_is_monotonic_and_rejects_negative() -> None:
    levels = [COMFORT_BAND_LABELS.index(comfort_band(v)) for v in np.linspace(0, 4, 400)]
    assert levels == sorted(levels)
    assert set(levels) == set(range(len(COMFORT_BAND_LABELS)))
    with pytest.raises(ConfigError, match=r"^a_w:"):
        comfort_band(-0.1)


def test_weighted_rms_and_vdv_reject_empty_or_nonfinite() -> None:
    with pytest.raises(ConfigError, match=r"^a_w_signal:"):
        weighted_rms(np.array([]))
    with pytest.raises(ConfigError, match=r"^a_w_signal:"):
        vdv(np.array([1.0, np.nan]), FS)
    with pytest.raises(ConfigError, match=r"^fs_hz:"):
        vdv(np.array([1.0]), 0.0)


# --- streaming accumulator -------------------------------------------------------------------

def test_accumulator_equals_batch_metrics() -> None:
    x = np.random.default_rng(11).normal(size=45_000)
    acc = ComfortAccumulator(FS)
    for chunk in np.array_split(x, 7):
        acc.update(chunk)
    a_wk = wk_filter(x, FS)
    assert acc.duration_s == pytest.approx(45.0)
    assert acc.a_w == pytest.approx(weighted_rms(a_wk), rel=1e-10)
    assert acc.vdv == pytest.approx(vdv(a_wk, FS), rel=1e-10)
    assert acc.peak_mps2 == pytest.approx(np.max(np.abs(a_wk)), rel=1e-10)
    assert acc.crest_factor == pytest.approx(acc.peak_mps2 / acc.a_w)


def test_accumulator_reset_totals_keeps_filter_state() -> None:
    x = np.random.default_rng(12).normal(size=20_000)
    acc = ComfortAccumulator(FS)
    acc.update(x[:8000])
    acc.reset_totals()
    assert (acc.duration_s, acc.a_w, acc.vdv) == (0.0, 0.0, 0.0)
    acc.update(x[8000:])
    second_minute = wk_filter(x, FS)[8000:]  # continues the filter, no new transient
    assert acc.a_w == pytest.approx(weighted_rms(second_minute), rel=1e-10)
    assert acc.duration_s == pytest.approx(12.0)


def test_accumulator_rejects_bad_samples_without_counting_them() -> None:
    acc = ComfortAccumulator(FS)
    with pytest.raises(ConfigError, match=r"^samples:"):
        acc.update(np.array([1.0, np.nan]))
    assert acc.duration_s == 0.0
