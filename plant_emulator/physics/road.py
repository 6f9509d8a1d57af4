"""Road inputs under the two wheel tracks: paper sine, ISO 8608 random profiles, bump, pothole.

Every road object has one method, `sample(t_s) -> (h1, h1_dot, h2, h2_dot)`: the road height
[m] and its time rate [m/s] under track 1 and track 2 (side 1: tyres 1, 2; side 2: tyres 3, 4
of `truck.py`) at the times `t_s` [s], as 1-D numpy arrays. The rate is analytic (the tyre
damper needs it), not a finite difference. Positions up positive (docs/ARCHITECTURE.md). The
vehicle runs at constant speed; distance along the road is x = v t (+ a start offset).

- `PaperSineRoad` / `paper_base_motion`: the paper's section 7 sine, the same on both tracks.
- `IsoRoad`: ISO 8608 classes A-H, sum of sinusoids, reproducible from a seed.
- `Bump` (half-sine), `Pothole` (flat bottom, cosine edges), on one or both tracks.
- `FlatRoad`, and `CompositeRoad` to add roads (a bump on a class-B road).

Params are frozen dataclasses validated in `__post_init__`; a bad value raises `ConfigError`
naming the field.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np

from firmware_py.core.errors import ConfigError, require, require_finite, require_finite_positive

__all__ = [
    "ISO8608_GD0_M3",
    "ISO8608_N0_CPM",
    "Bump",
    "CompositeRoad",
    "FlatRoad",
    "IsoRoad",
    "PaperSineRoad",
    "Pothole",
    "Road",
    "RoadSample",
    "iso8608_psd",
    "paper_base_motion",
]

RoadSample = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]
"""(h1 [m], h1_dot [m/s], h2 [m], h2_dot [m/s]) at the requested times."""


@runtime_checkable
class Road(Protocol):
    """What the plant needs from a road: heights and rates under both tracks at given times."""

    def sample(self, t_s: np.ndarray) -> RoadSample:
        """(h1, h1_dot, h2, h2_dot) at times `t_s` [s]: m, m/s, m, m/s."""
        ...


def _times(t_s: float | np.ndarray) -> np.ndarray:
    """`t_s` as a finite 1-D float array (a scalar becomes one sample)."""
    t = np.asarray(t_s, dtype=float)
    require(t.ndim <= 1, "t_s", "a scalar or a 1-D array", f"shape {t.shape}")
    t = np.atleast_1d(t)
    require(bool(np.all(np.isfinite(t))), "t_s", "finite everywhere", "NaN or inf")
    return t


def _kmh_to_mps(speed_kmh: float) -> float:
    return float(speed_kmh) / 3.6


def _check_tracks(tracks: tuple[int, ...]) -> None:
    require(isinstance(tracks, tuple) and len(tracks) > 0 and set(tracks) <= {1, 2}
            and len(set(tracks)) == len(tracks), "tracks",
            "a non-empty tuple of distinct track numbers from (1, 2)", tracks)


# ---------------------------------------------------------------------------------------------
# Paper sine (section 7)
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class PaperSineRoad:
    """x(t) = A sin(omega(t) t), omega(t) = 2 pi (f0 + |span sin(2 pi r t)|): paper section 7.

    The paper applies it as the sprung-mass (seat base) motion x_s; used as a road, the same
    signal is under both tracks (pure bounce, no roll input).

    As written the phase is omega(t) t, so the instantaneous frequency is
    (omega + t omega') / 2 pi, which grows with t: its peak is about 62 Hz in the second
    before t = 1 s and about 620 Hz before t = 10 s, not the 0.1-10 Hz the paper describes.
    That literal form is the default, the paper being the spec. `is_phase_integrated=True`
    gives the sweep the paper describes instead: phase = integral of omega dt (closed form),
    instantaneous frequency exactly omega(t) / 2 pi in [f0, f0 + span].

    omega' is discontinuous where sin(2 pi r t) = 0 (the kink of |.|); there the rate uses
    sgn(0) = 0, i.e. the mean of the two one-sided values of the t omega' term.
    """

    amplitude_m: float = 0.3  # paper section 7: A = 0.3, x_s in [-0.3, 0.3] m
    base_frequency_hz: float = 0.1  # paper section 7: 0.1 + |9.9 sin 2 pi t|
    sweep_span_hz: float = 9.9
    sweep_rate_hz: float = 1.0  # the "2 pi t" inside |sin|: one sweep cycle per 0.5 s
    is_phase_integrated: bool = False

    def __post_init__(self) -> None:
        require_finite("amplitude_m", self.amplitude_m)
        require(self.amplitude_m >= 0.0, "amplitude_m", ">= 0", self.amplitude_m)
        require_finite("base_frequency_hz", self.base_frequency_hz)
        require(self.base_frequency_hz >= 0.0, "base_frequency_hz", ">= 0",
                self.base_frequency_hz)
        require_finite("sweep_span_hz", self.sweep_span_hz)
        require(self.sweep_span_hz >= 0.0, "sweep_span_hz", ">= 0", self.sweep_span_hz)
        require_finite_positive("sweep_rate_hz", self.sweep_rate_hz)

    def motion(self, t_s: float | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(x [m], x_dot [m/s]) at times `t_s` [s], 1-D arrays."""
        t = _times(t_s)
        two_pi = 2.0 * math.pi
        r = self.sweep_rate_hz
        sin_sweep = np.sin(two_pi * r * t)
        omega = two_pi * (self.base_frequency_hz + self.sweep_span_hz * np.abs(sin_sweep))
        if self.is_phase_integrated:
            # integral_0^t |sin(2 pi r u)| du: 1/(pi r) per half period 1/(2 r), plus the rest
            at = np.abs(t)
            half_periods = np.floor(2.0 * r * at)
            rest = at - half_periods / (2.0 * r)
            integral = half_periods / (math.pi * r) + (1.0 - np.cos(two_pi * r * rest)) / (
                two_pi * r)
            phase = two_pi * (self.base_frequency_hz * t
                              + self.sweep_span_hz * np.sign(t) * integral)
            phase_rate = omega
        else:
            omega_dot = (two_pi * self.sweep_span_hz * np.sign(sin_sweep) * two_pi * r
                         * np.cos(two_pi * r * t))
            phase = omega * t
            phase_rate = omega + omega_dot * t
        return self.amplitude_m * np.sin(phase), self.amplitude_m * np.cos(phase) * phase_rate

    def sample(self, t_s: np.ndarray) -> RoadSample:
        """The same sine under both tracks: (x, x_dot, x, x_dot), m and m/s."""
        x, x_dot = self.motion(t_s)
        return x, x_dot, x.copy(), x_dot.copy()


_PAPER_SINE = PaperSineRoad()


def paper_base_motion(t: float | np.ndarray, amplitude_m: float = 0.3
                      ) -> tuple[float, float] | tuple[np.ndarray, np.ndarray]:
    """Paper section 7 base motion x_s(t) = 0.3 sin(omega(t) t) and its analytic rate.

    omega(t) = 2 pi (0.1 + |9.9 sin 2 pi t|), literal phase omega(t) t (see `PaperSineRoad`
    for what that does to the frequency). x_dot = A cos(omega t) (omega + t omega').

    Args:
        t: time, s: a float (floats are returned) or a 1-D array (arrays are returned).
        amplitude_m: A, m (paper: 0.3).

    Returns:
        (x_s [m], x_s_dot [m/s]).

    Raises:
        ConfigError: `t` is not finite, or `amplitude_m` < 0.
    """
    road = _PAPER_SINE if amplitude_m == 0.3 else PaperSineRoad(amplitude_m=amplitude_m)
    x, x_dot = road.motion(t)
    if np.ndim(t) == 0:
        return float(x[0]), float(x_dot[0])
    return x, x_dot


# ---------------------------------------------------------------------------------------------
# ISO 8608 random road
# ---------------------------------------------------------------------------------------------

ISO8608_N0_CPM = 0.1
"""Reference spatial frequency n0 of ISO 8608, cycles/m."""

ISO8608_WAVINESS = 2.0
"""Exponent w of Gd(n) = Gd(n0) (n / n0)^-w, ISO 8608 classification value."""

ISO8608_GD0_M3 = {
    "A": 16e-6,
    "B": 64e-6,
    "C": 256e-6,
    "D": 1024e-6,
    "E": 4096e-6,
    "F": 16384e-6,
    "G": 65536e-6,
    "H": 262144e-6,
}
"""Gd(n0) of each ISO 8608 class, m^3: the geometric mean of the class limits (not the upper
limit, not the arithmetic midpoint); each class is 4x the one before."""


def iso8608_psd(road_class: str, n_cpm: np.ndarray | float) -> np.ndarray:
    """Displacement PSD Gd(n) = Gd(n0) (n / n0)^-2 of an ISO 8608 class, m^3 (m^2 per cycle/m).

    One-sided, in spatial frequency n [cycles/m].

    Raises:
        ConfigError: `road_class` is not one of A-H, or an `n_cpm` is not > 0.
    """
    cls = _road_class(road_class)
    n = np.asarray(n_cpm, dtype=float)
    require(bool(np.all(np.isfinite(n) & (n > 0.0))), "n_cpm", "finite and > 0", n_cpm)
    return ISO8608_GD0_M3[cls] * (n / ISO8608_N0_CPM) ** (-ISO8608_WAVINESS)


def _road_class(road_class: str) -> str:
    require(isinstance(road_class, str) and road_class.upper() in ISO8608_GD0_M3,
            "road_class", "one of the ISO 8608 classes 'A'..'H'", road_class)
    return road_class.upper()


_UNIFORM_BLOCK = 512  # samples per block of the uniform-grid fast path
_ROWS_PER_PASS = 256  # blocks evaluated per matrix product (bounds memory)
_DIRECT_CHUNK = 2048  # samples per chunk of the general path


@dataclass(frozen=True)
class IsoRoad:
    """ISO 8608 random road profile of one class under two tracks, as functions of time.

    Sum of sinusoids (ISO 8608 Annex; Shinozuka's spectral representation):
    h(x) = sum_i sqrt(2 Gd(n_i) dn_i) cos(2 pi n_i x + phi_i), x = v t + start_m.

    Choices (all parameters, with these defaults):
    - spatial band `n_min_cpm`..`n_max_cpm` = 0.011-2.83 cycles/m (wavelengths 91 m to 0.35 m,
      the ISO 8608 range). In time that is n v: 0.24-63 Hz at 80 km/h, covering the
      ISO 2631-1 band; below the band the profile has no content (a point-contact tyre would
      otherwise see the short wavelengths a real tyre envelopes).
    - `n_components` = 512 log-spaced bins (64 per octave, dn/n = 1.1 %), so the resolved
      temporal spacing stays well inside the half-power width of the seat and axle modes. Each
      frequency is drawn uniformly inside its bin (so the profile does not repeat), and each
      amplitude carries the exact integral of Gd over the bin: the profile variance equals
      integral Gd dn over the band (`rms_height_m`), whatever the seed.
    - tracks: the same frequencies and amplitudes (so both have the class PSD exactly), and
      by default independent uniform phases (`coherence_corner_cpm=None`): uncorrelated tracks,
      the largest roll input; ISO 8608 gives no coherence. With `coherence_corner_cpm = n_c`,
      track 2's phases are track 1's plus a normal perturbation delta_i of variance n_i / n_c,
      so E[cos delta] = exp(-n / (2 n_c)) = |gamma(n)|: in the ensemble sense (over seeds, or
      over bands holding many components) the squared coherence is exp(-n / n_c), coherent
      at long wavelengths and uncorrelated at short ones, and the roll input h1 - h2 has the
      PSD 2 Gd(n) (1 - |gamma(n)|). (A Welch coherence of one record at a resolution finer
      than the component spacing reads 1: one sinusoid per bin is always coherent.) The
      exponential shape is this project's assumption, not a number from the standard.
    - reproducible: everything random comes from `numpy.random.default_rng(seed)`.

    `sample` on a uniformly spaced time array (the usual case: a run precomputed at 1 kHz or
    finer: within 1e-9 relative of a uniform grid) uses e^{i w (t0 + k dt)} =
    e^{i w t0} e^{i w k dt} and a few matrix products, about 0.4 s per 10^6 samples with the
    default 512 components; any other time array is evaluated directly in chunks (about
    30 us per sample, 50 us for a single-time call: fine per step, slow for long irregular
    arrays).
    """

    road_class: str
    speed_kmh: float
    seed: int = 0
    n_min_cpm: float = 0.011  # ISO 8608 range, lower end
    n_max_cpm: float = 2.83  # ISO 8608 range, upper end
    n_components: int = 512
    coherence_corner_cpm: float | None = None  # None: independent tracks
    start_m: float = 0.0  # road position at t = 0

    _n_cpm: np.ndarray = field(init=False, repr=False, compare=False)
    _amplitude_m: np.ndarray = field(init=False, repr=False, compare=False)
    _phase_1: np.ndarray = field(init=False, repr=False, compare=False)
    _phase_2: np.ndarray = field(init=False, repr=False, compare=False)
    _omega: np.ndarray = field(init=False, repr=False, compare=False)
    _coef: np.ndarray = field(init=False, repr=False, compare=False)
    _coef_ri: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "road_class", _road_class(self.road_class))
        require_finite_positive("speed_kmh", self.speed_kmh)
        require(isinstance(self.seed, int) and not isinstance(self.seed, bool)
                and self.seed >= 0, "seed", "an integer >= 0", self.seed)
        require_finite_positive("n_min_cpm", self.n_min_cpm)
        require_finite_positive("n_max_cpm", self.n_max_cpm)
        require(self.n_max_cpm > self.n_min_cpm, "n_max_cpm", f"> n_min_cpm ({self.n_min_cpm})",
                self.n_max_cpm)
        require(isinstance(self.n_components, int) and not isinstance(self.n_components, bool)
                and self.n_components >= 8, "n_components", "an integer >= 8",
                self.n_components)
        if self.coherence_corner_cpm is not None:
            require_finite_positive("coherence_corner_cpm", self.coherence_corner_cpm)
        require_finite("start_m", self.start_m)

        rng = np.random.default_rng(self.seed)
        edges = np.geomspace(self.n_min_cpm, self.n_max_cpm, self.n_components + 1)
        lo, hi = edges[:-1], edges[1:]
        n = lo + (hi - lo) * rng.random(self.n_components)
        # integral of Gd(n0) n0^2 n^-2 over [lo, hi] = Gd(sqrt(lo hi)) (hi - lo)
        gd0 = ISO8608_GD0_M3[self.road_class]
        bin_variance = 2.0 * gd0 * ISO8608_N0_CPM**2 * (1.0 / lo - 1.0 / hi)  # = A_i^2
        phase_1 = rng.uniform(0.0, 2.0 * math.pi, self.n_components)
        if self.coherence_corner_cpm is None:
            phase_2 = rng.uniform(0.0, 2.0 * math.pi, self.n_components)
        else:
            phase_2 = phase_1 + rng.normal(0.0, 1.0, self.n_components) * np.sqrt(
                n / self.coherence_corner_cpm)
        object.__setattr__(self, "_n_cpm", n)
        object.__setattr__(self, "_amplitude_m", np.sqrt(bin_variance))
        object.__setattr__(self, "_phase_1", phase_1)
        object.__setattr__(self, "_phase_2", phase_2)
        omega, coef = self._coefficients(self.speed_mps, self.start_m)
        object.__setattr__(self, "_omega", omega)
        object.__setattr__(self, "_coef", coef)
        # [Re c, -Im c]: Re(c e^{i p}) = Re(c) cos p - Im(c) sin p
        object.__setattr__(self, "_coef_ri", np.concatenate([coef.real, -coef.imag], axis=1))

    @property
    def speed_mps(self) -> float:
        """Vehicle speed, m/s."""
        return _kmh_to_mps(self.speed_kmh)

    @property
    def gd0_m3(self) -> float:
        """Gd(n0) of the class, m^3."""
        return ISO8608_GD0_M3[self.road_class]

    @property
    def spatial_frequencies_cpm(self) -> np.ndarray:
        """The components' spatial frequencies n_i, cycles/m (a copy)."""
        return self._n_cpm.copy()

    @property
    def amplitudes_m(self) -> np.ndarray:
        """The components' amplitudes sqrt(2 Gd dn), m (a copy)."""
        return self._amplitude_m.copy()

    @property
    def rms_height_m(self) -> float:
        """Exact r.m.s. height of each track's profile, m: sqrt(sum A_i^2 / 2)."""
        return float(np.sqrt(0.5 * np.sum(self._amplitude_m**2)))

    def psd_m3(self, n_cpm: np.ndarray | float) -> np.ndarray:
        """The class's target Gd(n), m^3 (see `iso8608_psd`)."""
        return iso8608_psd(self.road_class, n_cpm)

    def height_at_position(self, x_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(h1, h2) [m] at road positions `x_m` [m] (start_m not added), 1-D arrays."""
        x = np.atleast_1d(np.asarray(x_m, dtype=float))
        require(x.ndim == 1 and bool(np.all(np.isfinite(x))), "x_m",
                "a finite scalar or 1-D array", f"shape {x.shape}")
        h1, _, h2, _ = self.sample((x - self.start_m) / self.speed_mps)
        return h1, h2

    def sample(self, t_s: np.ndarray) -> RoadSample:
        """(h1 [m], h1_dot [m/s], h2 [m], h2_dot [m/s]) at times `t_s` [s].

        Raises:
            ConfigError: `t_s` is not a finite scalar or 1-D array.
        """
        t = _times(t_s)
        if t.size >= 2 * _UNIFORM_BLOCK:
            dt = (t[-1] - t[0]) / (t.size - 1)
            grid = t[0] + dt * np.arange(t.size)
            if dt > 0.0 and np.max(np.abs(t - grid)) <= 1e-9 * max(1.0, abs(t[-1])):
                out = self._uniform(t[0], dt, t.size)
                return out[0], out[1], out[2], out[3]
        out = self._direct(t)
        return out[0], out[1], out[2], out[3]

    # -- evaluation -------------------------------------------------------------------------

    def _coefficients(self, v: float, start_m: float) -> tuple[np.ndarray, np.ndarray]:
        """Angular frequencies w_i = 2 pi n_i v [rad/s] and the complex coefficients (4, M).

        Rows: height and rate of track 1, then of track 2, so that
        out = Re(coef * e^{i w t}) summed over the components.
        """
        k = 2.0 * math.pi * self._n_cpm  # rad/m
        omega = k * v
        c1 = self._amplitude_m * np.exp(1j * (self._phase_1 + k * start_m))
        c2 = self._amplitude_m * np.exp(1j * (self._phase_2 + k * start_m))
        return omega, np.stack([c1, 1j * omega * c1, c2, 1j * omega * c2])

    def _direct(self, t: np.ndarray) -> np.ndarray:
        omega = self._omega
        out = np.empty((4, t.size))
        for a in range(0, t.size, _DIRECT_CHUNK):
            phase = np.outer(omega, t[a : a + _DIRECT_CHUNK])  # (M, chunk)
            out[:, a : a + _DIRECT_CHUNK] = self._coef_ri @ np.concatenate(
                [np.cos(phase), np.sin(phase)])
        return out

    def _uniform(self, t0: float, dt: float, size: int) -> np.ndarray:
        omega, coef = self._omega, self._coef
        K = _UNIFORM_BLOCK
        n_blocks = -(-size // K)
        step = np.exp(1j * np.outer(omega, dt * np.arange(K)))  # (M, K)
        step_ri = np.concatenate([step.real, step.imag])  # (2M, K)
        out = np.empty((4, n_blocks * K))
        for b0 in range(0, n_blocks, _ROWS_PER_PASS):
            blocks = np.arange(b0, min(n_blocks, b0 + _ROWS_PER_PASS))
            start = np.exp(1j * np.outer(t0 + dt * K * blocks, omega))  # (nb, M)
            rows = coef[:, None, :] * start[None, :, :]  # (4, nb, M)
            rows = rows.reshape(-1, omega.size)
            # Re(r s) = Re(r) Re(s) - Im(r) Im(s)
            vals = np.concatenate([rows.real, -rows.imag], axis=1) @ step_ri  # (4 nb, K)
            vals = vals.reshape(4, blocks.size * K)
            out[:, b0 * K : b0 * K + blocks.size * K] = vals
        return out[:, :size]


# ---------------------------------------------------------------------------------------------
# Discrete events
# ---------------------------------------------------------------------------------------------


def _place(tracks: tuple[int, ...], h: np.ndarray, h_dot: np.ndarray) -> RoadSample:
    zero = np.zeros_like(h)
    h1, d1 = (h, h_dot) if 1 in tracks else (zero, zero)
    h2, d2 = (h.copy(), h_dot.copy()) if 2 in tracks else (zero.copy(), zero.copy())
    return h1, d1, h2, d2


@dataclass(frozen=True, slots=True)
class Bump:
    """Half-sine bump: h = H sin(pi (x - x0) / L) for x0 <= x <= x0 + L, else 0.

    x = v t. The slope jumps at both ends (a half-sine, not a 1 - cos haversine); the rate is
    analytic inside and zero outside. Use `Bump.at_time` to place it by the time the wheel
    reaches it.
    """

    height_m: float = 0.05
    length_m: float = 0.5
    start_m: float = 10.0  # road position where the bump begins
    speed_kmh: float = 30.0
    tracks: tuple[int, ...] = (1, 2)

    def __post_init__(self) -> None:
        require_finite_positive("height_m", self.height_m)
        require_finite_positive("length_m", self.length_m)
        require_finite("start_m", self.start_m)
        require_finite_positive("speed_kmh", self.speed_kmh)
        _check_tracks(self.tracks)

    @classmethod
    def at_time(cls, start_s: float, speed_kmh: float, **kwargs: object) -> Bump:
        """A bump the wheel reaches at time `start_s` [s] driving at `speed_kmh`."""
        require_finite("start_s", start_s)
        require_finite_positive("speed_kmh", speed_kmh)
        return cls(start_m=start_s * _kmh_to_mps(speed_kmh), speed_kmh=speed_kmh,
                   **kwargs)  # type: ignore[arg-type]

    def sample(self, t_s: np.ndarray) -> RoadSample:
        """(h1, h1_dot, h2, h2_dot): the bump on the chosen tracks, zero on the other."""
        t = _times(t_s)
        v = _kmh_to_mps(self.speed_kmh)
        xi = (v * t - self.start_m) / self.length_m
        inside = (xi >= 0.0) & (xi <= 1.0)
        h = np.where(inside, self.height_m * np.sin(math.pi * xi), 0.0)
        h_dot = np.where(inside, self.height_m * math.pi * v / self.length_m
                         * np.cos(math.pi * xi), 0.0)
        return _place(self.tracks, h, h_dot)


@dataclass(frozen=True, slots=True)
class Pothole:
    """Pothole of depth D and length L: flat bottom, half-cosine edges of length e.

    Over [x0, x0 + e] the road falls as -D (1 - cos(pi s / e)) / 2, stays at -D, and rises
    symmetrically over the last e; e = L / 2 gives a full raised-cosine dip. The slope is
    continuous (a point-contact tyre on a square edge would see an infinite rate).
    `edge_m = None` means e = L / 4.
    """

    depth_m: float = 0.05
    length_m: float = 0.6
    start_m: float = 10.0  # road position where the pothole begins
    speed_kmh: float = 30.0
    tracks: tuple[int, ...] = (1,)
    edge_m: float | None = None

    def __post_init__(self) -> None:
        require_finite_positive("depth_m", self.depth_m)
        require_finite_positive("length_m", self.length_m)
        require_finite("start_m", self.start_m)
        require_finite_positive("speed_kmh", self.speed_kmh)
        _check_tracks(self.tracks)
        if self.edge_m is not None:
            require_finite_positive("edge_m", self.edge_m)
            require(2.0 * self.edge_m <= self.length_m, "edge_m",
                    f"<= length_m / 2 ({self.length_m / 2})", self.edge_m)

    @classmethod
    def at_time(cls, start_s: float, speed_kmh: float, **kwargs: object) -> Pothole:
        """A pothole the wheel reaches at time `start_s` [s] driving at `speed_kmh`."""
        require_finite("start_s", start_s)
        require_finite_positive("speed_kmh", speed_kmh)
        return cls(start_m=start_s * _kmh_to_mps(speed_kmh), speed_kmh=speed_kmh,
                   **kwargs)  # type: ignore[arg-type]

    @property
    def edge_length_m(self) -> float:
        """Length e of each cosine edge, m."""
        return self.length_m / 4.0 if self.edge_m is None else float(self.edge_m)

    def sample(self, t_s: np.ndarray) -> RoadSample:
        """(h1, h1_dot, h2, h2_dot): the pothole on the chosen tracks, zero on the other."""
        t = _times(t_s)
        v = _kmh_to_mps(self.speed_kmh)
        e, L, D = self.edge_length_m, self.length_m, self.depth_m
        s = v * t - self.start_m
        # distance into the nearer edge, measured from the road surface
        into = np.clip(np.minimum(s, L - s), 0.0, e)
        h = -0.5 * D * (1.0 - np.cos(math.pi * into / e))
        slope = -0.5 * D * math.pi / e * np.sin(math.pi * into / e)  # dh/d(into)
        direction = np.where(s <= 0.5 * L, 1.0, -1.0)  # d(into)/ds on each side
        on_edge = (s > 0.0) & (s < L) & (into < e)
        h_dot = np.where(on_edge, slope * direction * v, 0.0)
        return _place(self.tracks, h, h_dot)


@dataclass(frozen=True, slots=True)
class FlatRoad:
    """A perfectly flat road: zero height and rate on both tracks."""

    def sample(self, t_s: np.ndarray) -> RoadSample:
        """Four zero arrays shaped like `t_s`."""
        t = _times(t_s)
        return tuple(np.zeros_like(t) for _ in range(4))  # type: ignore[return-value]


@dataclass(frozen=True, slots=True)
class CompositeRoad:
    """The sum of several roads (heights and rates add): say, a bump on a class-B road.

    Parts that have a `speed_kmh` must agree on it (one vehicle, one speed).
    """

    parts: tuple[Road, ...]

    def __post_init__(self) -> None:
        require(isinstance(self.parts, tuple) and len(self.parts) > 0, "parts",
                "a non-empty tuple of roads", self.parts)
        for part in self.parts:
            require(isinstance(part, Road), "parts", "roads with a sample(t_s) method", part)
        speeds = {float(p.speed_kmh) for p in self.parts if hasattr(p, "speed_kmh")}
        if len(speeds) > 1:
            raise ConfigError(f"parts: must share one speed_kmh, got {sorted(speeds)}")

    def sample(self, t_s: np.ndarray) -> RoadSample:
        """Sum of the parts' (h1, h1_dot, h2, h2_dot)."""
        t = _times(t_s)
        total = [np.zeros_like(t) for _ in range(4)]
        for part in self.parts:
            for acc, arr in zip(total, part.sample(t), strict=True):
                acc += arr
        return total[0], total[1], total[2], total[3]
