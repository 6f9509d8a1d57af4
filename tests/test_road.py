"""Road inputs: paper sine, ISO 8608 profiles, bump, pothole (plant_emulator/physics/road.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.signal as ss

from firmware_py.core.errors import ConfigError
from plant_emulator.physics.road import (
    ISO8608_GD0_M3,
    Bump,
    CompositeRoad,
    FlatRoad,
    IsoRoad,
    PaperSineRoad,
    Pothole,
    Road,
    iso8608_psd,
    paper_base_motion,
)

DX_M = 0.05  # spatial sampling for PSD estimates: Nyquist 10 cycles/m > 2.83
PROFILE_M = 16_000.0
NPERSEG = 16_384  # 819 m segments: resolution 0.0012 cycles/m, ~38 Welch averages
OCTAVES = [(0.011 * 2**k, 0.022 * 2**k) for k in range(8)]  # 0.011 .. 2.816 cycles/m


def _profile(road: IsoRoad) -> tuple[np.ndarray, np.ndarray]:
    """Both tracks on a uniform spatial grid, obtained through sample(t) with t = x / v."""
    t = np.arange(int(PROFILE_M / DX_M)) * DX_M / road.speed_mps
    h1, _, h2, _ = road.sample(t)
    return h1, h2


def _octave_power_ratios(h: np.ndarray, gd0_m3: float) -> np.ndarray:
    """Welch band power / integral of Gd over each octave band."""
    n, psd = ss.welch(h, fs=1.0 / DX_M, nperseg=NPERSEG)
    dn = n[1] - n[0]
    ratios = []
    for lo, hi in OCTAVES:
        est = psd[(n >= lo) & (n < hi)].sum() * dn
        target = gd0_m3 * 0.1**2 * (1.0 / lo - 1.0 / hi)
        ratios.append(est / target)
    return np.array(ratios)


@pytest.fixture(scope="module")
def class_c() -> tuple[IsoRoad, np.ndarray, np.ndarray]:
    road = IsoRoad("C", 60.0, seed=3)
    return (road, *_profile(road))


# --- ISO 8608 ---------------------------------------------------------------------------------

def test_class_values_are_geometric_means_and_step_by_four() -> None:
    assert ISO8608_GD0_M3["A"] == pytest.approx(16e-6)
    assert ISO8608_GD0_M3["C"] == pytest.approx(256e-6)  # not 512e-6 (upper) nor 320e-6 (mid)
    values = [ISO8608_GD0_M3[c] for c in "ABCDEFGH"]
    assert values[-1] == pytest.approx(262144e-6)
    np.testing.assert_allclose(np.array(values[1:]) / values[:-1], 4.0)
    assert iso8608_psd("B", 0.2) == pytest.approx(64e-6 / 4)  # (n/n0)^-2


def test_psd_matches_class_c_in_octave_bands(class_c: tuple[IsoRoad, np.ndarray, np.ndarray]
                                             ) -> None:
    # Amplitudes are deterministic (only phases are random), so each band's power is exact by
    # construction; what remains is Welch's bias: Hann leakage on the steep n^-2 slope and the
    # per-segment mean removal, up to ~10 % in the lowest octave. Hence +-15 %, per band.
    road, h1, h2 = class_c
    for h in (h1, h2):
        ratios = _octave_power_ratios(h, road.gd0_m3)
        assert np.all(np.abs(ratios - 1.0) < 0.15), ratios


def test_class_c_is_four_times_class_b_in_psd() -> None:
    b = IsoRoad("B", 60.0, seed=11)
    c = IsoRoad("C", 60.0, seed=12)  # other seed: not the same profile scaled
    n, psd_b = ss.welch(_profile(b)[0], fs=1 / DX_M, nperseg=NPERSEG)
    _, psd_c = ss.welch(_profile(c)[0], fs=1 / DX_M, nperseg=NPERSEG)
    band = (n >= 0.011) & (n < 2.83)
    assert psd_c[band].sum() / psd_b[band].sum() == pytest.approx(4.0, rel=0.1)
    for lo, hi in OCTAVES:
        m = (n >= lo) & (n < hi)
        assert psd_c[m].sum() / psd_b[m].sum() == pytest.approx(4.0, rel=0.2)


def test_rms_height_is_the_band_integral_of_gd(class_c: tuple[IsoRoad, np.ndarray, np.ndarray]
                                               ) -> None:
    road, h1, h2 = class_c
    expected = math.sqrt(256e-6 * 0.1**2 * (1 / 0.011 - 1 / 2.83))
    assert road.rms_height_m == pytest.approx(expected, rel=1e-12)
    for h in (h1, h2):
        assert np.std(h) == pytest.approx(expected, rel=0.1)


def test_tracks_differ_but_share_the_psd(class_c: tuple[IsoRoad, np.ndarray, np.ndarray]
                                         ) -> None:
    road, h1, h2 = class_c
    assert abs(np.corrcoef(h1, h2)[0, 1]) < 0.2
    assert np.sqrt(np.mean((h1 - h2) ** 2)) > road.rms_height_m  # ~sqrt(2) x when independent
    np.testing.assert_allclose(_octave_power_ratios(h1, road.gd0_m3),
                               _octave_power_ratios(h2, road.gd0_m3), rtol=0.1)


def _roll_model(lo: float, hi: float, corner_cpm: float) -> float:
    """Band average of 1 - |gamma(n)| = 1 - exp(-n / 2 n_c), weighted by Gd ~ n^-2."""
    n = np.geomspace(lo, hi, 1000)
    return float(np.sum(n**-2 * (1 - np.exp(-n / (2 * corner_cpm)))) / np.sum(n**-2))


def test_coherence_model_sets_the_roll_input_spectrum() -> None:
    # The roll input h1 - h2 has PSD 2 Gd (1 - |gamma|). Per octave, 64 random phase
    # perturbations leave a scatter of up to ~30 % around the model (seen over seeds 0-3),
    # hence the [0.6, 1.6] band; the model itself spans 0.05 (long waves) to 1 (short).
    corner = 0.1
    road = IsoRoad("C", 60.0, seed=4, coherence_corner_cpm=corner)
    h1, h2 = _profile(road)
    roll = _octave_power_ratios(h1 - h2, road.gd0_m3) / 2.0
    model = np.array([_roll_model(lo, hi, corner) for lo, hi in OCTAVES])
    assert np.all((roll / model > 0.6) & (roll / model < 1.6)), roll / model
    assert model[0] < 0.1 and model[-1] > 0.99
    # the same road with independent tracks: full roll input at long wavelengths too
    independent = IsoRoad("C", 60.0, seed=4)
    g1, g2 = _profile(independent)
    roll0 = _octave_power_ratios(g1 - g2, road.gd0_m3) / 2.0
    assert np.all((roll0 > 0.6) & (roll0 < 1.6)), roll0
    assert roll[0] < 0.2 * roll0[0]
    # and the coherent road keeps the class PSD on track 2
    ratios = _octave_power_ratios(h2, road.gd0_m3)
    assert np.all(np.abs(ratios - 1.0) < 0.15), ratios


def test_seed_reproduces_and_different_seeds_differ() -> None:
    t = np.linspace(0.0, 5.0, 5001)
    a = IsoRoad("B", 50.0, seed=7).sample(t)
    b = IsoRoad("B", 50.0, seed=7).sample(t)
    c = IsoRoad("B", 50.0, seed=8).sample(t)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)
    assert np.max(np.abs(a[0] - c[0])) > 1e-3


def test_rates_equal_numerical_derivatives_of_heights() -> None:
    road = IsoRoad("D", 90.0, seed=2)  # 25 m/s: up to 71 Hz in time
    dt = 1e-5
    t = 3.0 + np.arange(20_001) * dt
    h1, d1, h2, d2 = road.sample(t)
    scale = np.max(np.abs(d1))
    np.testing.assert_allclose(np.gradient(h1, dt)[1:-1], d1[1:-1], atol=1e-3 * scale)
    np.testing.assert_allclose(np.gradient(h2, dt)[1:-1], d2[1:-1], atol=1e-3 * scale)


def test_uniform_fast_path_equals_direct_evaluation() -> None:
    road = IsoRoad("C", 70.0, seed=5)
    t = np.arange(6000) / 1000.0 + 2.0
    fast = road.sample(t)  # uniform grid
    perm = np.random.default_rng(0).permutation(t.size)
    direct = road.sample(t[perm])  # not uniform: evaluated directly
    for f, d in zip(fast, direct, strict=True):
        np.testing.assert_allclose(f[perm], d, rtol=0, atol=1e-10 * max(1.0, np.abs(f).max()))


def test_time_maps_to_position_at_the_given_speed() -> None:
    road = IsoRoad("B", 36.0, seed=1)  # 10 m/s
    t = np.linspace(0.0, 3.0, 301)
    h1, _, h2, _ = road.sample(t)
    p1, p2 = road.height_at_position(10.0 * t)
    np.testing.assert_allclose(h1, p1, atol=1e-12)
    np.testing.assert_allclose(h2, p2, atol=1e-12)


def test_temporal_content_scales_with_speed() -> None:
    # f = n v: at 36 km/h the 2.83 cycles/m limit is 28.3 Hz; nothing well above it
    road = IsoRoad("C", 36.0, seed=9)
    fs = 200.0
    h1 = road.sample(np.arange(int(400 * fs)) / fs)[0]
    f, psd = ss.welch(h1, fs=fs, nperseg=4096)
    in_band = psd[(f > 5) & (f < 25)].mean()
    above = psd[(f > 35) & (f < 90)].mean()
    assert above < 1e-4 * in_band
    # temporal PSD = Gd(f / v) / v
    m = (f > 2) & (f < 20)
    ratio = psd[m].sum() / (iso8608_psd("C", f[m] / 10.0) / 10.0).sum()
    assert ratio == pytest.approx(1.0, rel=0.15)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [({"road_class": "I"}, "road_class"), ({"road_class": 3}, "road_class"),
     ({"speed_kmh": 0.0}, "speed_kmh"), ({"speed_kmh": float("nan")}, "speed_kmh"),
     ({"seed": -1}, "seed"), ({"seed": 1.5}, "seed"), ({"n_components": 4}, "n_components"),
     ({"n_max_cpm": 0.01}, "n_max_cpm"), ({"coherence_corner_cpm": -1.0},
                                           "coherence_corner_cpm")],
)
def test_iso_road_validation_names_the_field(kwargs: dict[str, object], field: str) -> None:
    args: dict[str, object] = {"road_class": "B", "speed_kmh": 50.0, "seed": 0}
    args.update(kwargs)
    with pytest.raises(ConfigError, match=rf"^{field}:"):
        IsoRoad(**args)  # type: ignore[arg-type]


def test_lower_case_class_is_accepted() -> None:
    assert IsoRoad("c", 50.0).road_class == "C"


# --- paper sine --------------------------------------------------------------------------------

def test_paper_base_motion_is_the_section_7_formula() -> None:
    for t in (0.0, 0.125, 0.3, 1.7):
        omega = 2 * math.pi * (0.1 + abs(9.9 * math.sin(2 * math.pi * t)))
        x, _ = paper_base_motion(t)
        assert isinstance(x, float)
        assert x == pytest.approx(0.3 * math.sin(omega * t), abs=1e-12)


@pytest.mark.parametrize("is_integrated", [False, True])
def test_paper_sine_rate_is_the_derivative(is_integrated: bool) -> None:
    road = PaperSineRoad(is_phase_integrated=is_integrated)
    dt = 1e-6
    t = np.arange(2_000_000) * dt  # 0 .. 2 s
    x, x_dot = road.motion(t)
    num = np.gradient(x, dt)
    kink = np.abs(np.sin(2 * np.pi * t)) < 1e-3  # |sin| has a kink: one-sided rates differ
    keep = ~kink
    keep[[0, -1]] = False
    np.testing.assert_allclose(num[keep], x_dot[keep], atol=1e-3 * np.abs(x_dot).max())


def test_paper_sine_literal_phase_runs_past_10_hz_integrated_does_not() -> None:
    t = np.linspace(0.0, 3.0, 300_001)
    _, literal_rate = PaperSineRoad().motion(t)
    _, swept_rate = PaperSineRoad(is_phase_integrated=True).motion(t)
    limit = 0.3 * 2 * math.pi * 10.0  # A * omega_max
    assert np.abs(swept_rate).max() <= limit * (1 + 1e-9)
    assert np.abs(literal_rate).max() > 5 * limit


def test_paper_sine_road_is_the_same_on_both_tracks() -> None:
    t = np.linspace(0.0, 1.0, 1001)
    h1, d1, h2, d2 = PaperSineRoad().sample(t)
    np.testing.assert_array_equal(h1, h2)
    np.testing.assert_array_equal(d1, d2)
    x, x_dot = paper_base_motion(t)
    np.testing.assert_array_equal(h1, x)
    np.testing.assert_array_equal(d1, x_dot)
    assert np.abs(h1).max() <= 0.3


# --- bump and pothole -------------------------------------------------------------------------

def test_bump_peak_height_and_extent() -> None:
    bump = Bump(height_m=0.08, length_m=0.6, start_m=12.0, speed_kmh=36.0)  # 10 m/s
    t = np.arange(0.0, 2.5, 1e-5)
    h1, d1, h2, d2 = bump.sample(t)
    assert h1.max() == pytest.approx(0.08, rel=1e-6)
    assert t[np.argmax(h1)] == pytest.approx((12.0 + 0.3) / 10.0, abs=2e-5)
    nonzero = t[h1 > 0.0]
    assert nonzero.min() == pytest.approx(1.2, abs=2e-5)
    assert nonzero.max() == pytest.approx(1.26, abs=2e-5)
    assert np.all(h1 >= 0.0)
    np.testing.assert_array_equal(h1, h2)
    inside = (t > 1.2 + 1e-4) & (t < 1.26 - 1e-4)
    np.testing.assert_allclose(np.gradient(h1, 1e-5)[inside], d1[inside], rtol=0,
                               atol=1e-3 * np.abs(d1).max())
    assert np.abs(d1).max() == pytest.approx(0.08 * math.pi * 10.0 / 0.6, rel=1e-6)


def test_bump_at_time_on_one_track() -> None:
    bump = Bump.at_time(2.0, speed_kmh=54.0, height_m=0.05, length_m=1.5, tracks=(2,))
    t = np.arange(0.0, 3.0, 1e-4)
    h1, d1, h2, _ = bump.sample(t)
    assert not h1.any() and not d1.any()
    assert t[h2 > 0].min() == pytest.approx(2.0, abs=2e-4)
    assert t[np.argmax(h2)] == pytest.approx(2.0 + 0.75 / 15.0, abs=2e-4)


def test_pothole_depth_extent_and_rate() -> None:
    hole = Pothole(depth_m=0.04, length_m=0.8, start_m=5.0, speed_kmh=36.0, tracks=(1,))
    t = np.arange(0.0, 1.0, 1e-5)
    h1, d1, h2, d2 = hole.sample(t)
    assert h1.min() == pytest.approx(-0.04, rel=1e-9)
    assert not h2.any() and not d2.any()
    below = t[h1 < 0.0]
    assert below.min() == pytest.approx(0.5, abs=2e-5)
    assert below.max() == pytest.approx(0.58, abs=2e-5)
    bottom = t[h1 <= -0.04 + 1e-12]  # flat bottom of L - 2e = 0.4 m
    assert bottom.max() - bottom.min() == pytest.approx(0.4 / 10.0, abs=1e-4)
    np.testing.assert_allclose(np.gradient(h1, 1e-5)[1:-1], d1[1:-1], rtol=0,
                               atol=1e-3 * np.abs(d1).max())
    assert np.all(h1 <= 0.0)


def test_event_validation_names_the_field() -> None:
    with pytest.raises(ConfigError, match=r"^height_m:"):
        Bump(height_m=0.0)
    with pytest.raises(ConfigError, match=r"^tracks:"):
        Bump(tracks=(3,))
    with pytest.raises(ConfigError, match=r"^tracks:"):
        Pothole(tracks=())
    with pytest.raises(ConfigError, match=r"^edge_m:"):
        Pothole(length_m=0.5, edge_m=0.3)
    with pytest.raises(ConfigError, match=r"^t_s:"):
        Bump().sample(np.array([0.0, np.nan]))


# --- the common interface ---------------------------------------------------------------------

def test_every_road_has_sample_returning_four_arrays() -> None:
    t = np.linspace(0.0, 2.0, 2001)
    roads = [PaperSineRoad(), IsoRoad("A", 40.0), Bump(speed_kmh=40.0), Pothole(speed_kmh=40.0),
             FlatRoad()]
    for road in roads:
        assert isinstance(road, Road)
        out = road.sample(t)
        assert len(out) == 4
        assert all(a.shape == t.shape for a in out)


def test_composite_road_adds_parts_and_checks_speed() -> None:
    iso, bump = IsoRoad("B", 40.0, seed=1), Bump(speed_kmh=40.0, start_m=5.0)
    t = np.linspace(0.0, 1.0, 1001)
    total = CompositeRoad((iso, bump, FlatRoad())).sample(t)
    for got, a, b in zip(total, iso.sample(t), bump.sample(t), strict=True):
        np.testing.assert_allclose(got, a + b, atol=1e-15)
    with pytest.raises(ConfigError, match=r"^parts:"):
        CompositeRoad((iso, Bump(speed_kmh=50.0)))
