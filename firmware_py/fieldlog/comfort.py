"""ISO 2631-1 whole-body vibration metrics for the seated driver: Wk, a_w, VDV, SEAT %, A(8).

Pure numpy (no scipy: this module runs on the ECU). Everything here is a function of the
samples handed in; nothing reads a clock, a file or a bus.

Frequency weighting Wk (ISO 2631-1:1997 clause 6.4 and Annex A, vertical z-axis, seated; the
filter definition of ISO 8041): H(s) = Hh(s) * Hl(s) * Ht(s) * Hs(s), with w_i = 2*pi*f_i,

- band-limiting high-pass  Hh = s^2 / (s^2 + w1 s / Q1 + w1^2),       f1 = 0.4 Hz, Q1 = 1/sqrt 2
- band-limiting low-pass   Hl = w2^2 / (s^2 + w2 s / Q2 + w2^2),      f2 = 100 Hz, Q2 = 1/sqrt 2
- a-v transition           Ht = (1 + s/w3) / (1 + s/(Q4 w4) + s^2/w4^2), f3 = f4 = 12.5 Hz,
                                                                        Q4 = 0.63
- upward step              Hs = (s^2 + w5 s/Q5 + w5^2) / (s^2 + w6 s/Q6 + w6^2),
                                f5 = 2.37 Hz, Q5 = 0.91, f6 = 3.35 Hz, Q6 = 0.91, gain 1.

The upward step is used with gain 1 as written (low-frequency gain (w5/w6)^2 = 0.5005, high-
frequency gain 1). Scaling it to a DC gain of 1 doubles Wk: a known mistake in public code.

Digital filter: each analog biquad is discretised on its own with the bilinear transform,
pre-warped at the section's characteristic frequency (f1, f2, f3 = f4, sqrt(f5 f6)), then the
four sections run in cascade. The cascade is evaluated exactly (to round-off) in blocks through
its state-space form so that long records cost a few numpy matrix products instead of a Python
loop per sample; the result is the same as the usual transposed direct-form II recursion.

Sample-rate validity: `MIN_SAMPLE_RATE_HZ` = 500 Hz. The bilinear transform compresses the
frequency axis towards Nyquist, so the error grows with f / fs. Measured against the analog
|Wk| over the ISO 2631-1 band 0.5-80 Hz, the worst deviation (always at 80 Hz, digital low)
is -5.7 % at fs = 500 Hz, -1.4 % at 1000 Hz and -0.35 % at 2000 Hz; over 0.5-40 Hz it is
1.5 %, 0.35 % and 0.09 %. Below 500 Hz the 100 Hz band limit nears Nyquist and the filter is
refused.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from firmware_py.core.errors import ConfigError, require, require_finite, require_finite_positive

__all__ = [
    "COMFORT_BAND_LABELS",
    "COMFORT_BAND_LIMITS_MPS2",
    "ComfortAccumulator",
    "MIN_SAMPLE_RATE_HZ",
    "WkFilter",
    "WkParams",
    "a8",
    "comfort_band",
    "vdv",
    "weighted_rms",
    "wk_biquads",
    "wk_filter",
    "wk_weighting",
]

MIN_SAMPLE_RATE_HZ = 500.0
"""Lowest sample rate the digital Wk filter accepts (see the module docstring)."""

EIGHT_HOURS_S = 8.0 * 3600.0
"""Reference duration of the daily exposure A(8) (EU directive 2002/44/EC), s."""


@dataclass(frozen=True, slots=True)
class WkParams:
    """Wk filter constants, ISO 2631-1:1997 Annex A; the defaults are the standard's."""

    f1_hz: float = 0.4  # band-limiting high-pass corner
    q1: float = 1.0 / math.sqrt(2.0)
    f2_hz: float = 100.0  # band-limiting low-pass corner
    q2: float = 1.0 / math.sqrt(2.0)
    f3_hz: float = 12.5  # a-v transition, numerator zero
    f4_hz: float = 12.5  # a-v transition, pole pair
    q4: float = 0.63
    f5_hz: float = 2.37  # upward step, numerator pair
    q5: float = 0.91
    f6_hz: float = 3.35  # upward step, denominator pair
    q6: float = 0.91

    def __post_init__(self) -> None:
        for name in ("f1_hz", "q1", "f2_hz", "q2", "f3_hz", "f4_hz", "q4", "f5_hz", "q5",
                     "f6_hz", "q6"):
            require_finite_positive(name, getattr(self, name))


WK = WkParams()


# ---------------------------------------------------------------------------------------------
# Analog definition
# ---------------------------------------------------------------------------------------------


def _analog_sections(p: WkParams) -> list[tuple[tuple[float, float, float],
                                                tuple[float, float, float], float]]:
    """The four analog biquads as ((B2, B1, B0), (A2, A1, A0), prewarp frequency in Hz).

    H_k(s) = (B2 s^2 + B1 s + B0) / (A2 s^2 + A1 s + A0).
    """
    w1, w2 = 2 * math.pi * p.f1_hz, 2 * math.pi * p.f2_hz
    w3, w4 = 2 * math.pi * p.f3_hz, 2 * math.pi * p.f4_hz
    w5, w6 = 2 * math.pi * p.f5_hz, 2 * math.pi * p.f6_hz
    return [
        ((1.0, 0.0, 0.0), (1.0, w1 / p.q1, w1 * w1), p.f1_hz),  # Hh
        ((0.0, 0.0, w2 * w2), (1.0, w2 / p.q2, w2 * w2), p.f2_hz),  # Hl
        ((0.0, 1.0 / w3, 1.0), (1.0 / (w4 * w4), 1.0 / (p.q4 * w4), 1.0),
         math.sqrt(p.f3_hz * p.f4_hz)),  # Ht
        ((1.0, w5 / p.q5, w5 * w5), (1.0, w6 / p.q6, w6 * w6),
         math.sqrt(p.f5_hz * p.f6_hz)),  # Hs, gain 1 (not scaled to DC gain 1)
    ]


def wk_weighting(f_hz: float, params: WkParams = WK) -> float:
    """|Wk(j 2 pi f)|: the ISO 2631-1 vertical (z, seated) frequency weighting, dimensionless.

    Evaluates the analog definition H = Hh * Hl * Ht * Hs (ISO 2631-1:1997 Annex A, ISO 8041)
    exactly, with overall gain 1 (peak 1.054 near 6.3 Hz; 0.4825 at 1 Hz).

    Args:
        f_hz: frequency, Hz, finite and >= 0.
        params: the filter constants; the standard's by default.

    Raises:
        ConfigError: `f_hz` is not a finite number >= 0.
    """
    require_finite("f_hz", f_hz)
    require(f_hz >= 0.0, "f_hz", "a finite number >= 0", f_hz)
    s = 2j * math.pi * float(f_hz)
    h = 1.0 + 0.0j
    for (b2, b1, b0), (a2, a1, a0), _ in _analog_sections(params):
        h *= (b2 * s * s + b1 * s + b0) / (a2 * s * s + a1 * s + a0)
    return abs(h)


# ---------------------------------------------------------------------------------------------
# Digital filter
# ---------------------------------------------------------------------------------------------


def _check_fs(fs_hz: float) -> float:
    require_finite_positive("fs_hz", fs_hz)
    require(fs_hz >= MIN_SAMPLE_RATE_HZ, "fs_hz", f">= {MIN_SAMPLE_RATE_HZ:g} Hz for the Wk "
            "filter (bilinear transform validity)", fs_hz)
    return float(fs_hz)


def wk_biquads(fs_hz: float, params: WkParams = WK) -> np.ndarray:
    """Second-order sections of the digital Wk filter, shape (4, 6), rows [b0 b1 b2 1 a1 a2].

    Each analog section (Hh, Hl, Ht, Hs) is mapped with the bilinear transform
    s = K (1 - z^-1) / (1 + z^-1), K = w0 / tan(w0 / (2 fs)), pre-warped so that the digital
    response equals the analog one at that section's own frequency w0 (f1, f2, f3 = f4,
    sqrt(f5 f6)). The row layout is scipy's "sos" layout, for cross-checks on the bench.

    Args:
        fs_hz: sample rate, Hz, >= `MIN_SAMPLE_RATE_HZ`.

    Raises:
        ConfigError: `fs_hz` is not finite or below `MIN_SAMPLE_RATE_HZ`.
    """
    fs = _check_fs(fs_hz)
    sos = np.empty((4, 6))
    for row, ((B2, B1, B0), (A2, A1, A0), f0) in enumerate(_analog_sections(params)):
        w0 = 2.0 * math.pi * f0
        K = w0 / math.tan(w0 / (2.0 * fs))
        K2 = K * K
        b = (B2 * K2 + B1 * K + B0, 2.0 * (B0 - B2 * K2), B2 * K2 - B1 * K + B0)
        a = (A2 * K2 + A1 * K + A0, 2.0 * (A0 - A2 * K2), A2 * K2 - A1 * K + A0)
        sos[row] = (b[0] / a[0], b[1] / a[0], b[2] / a[0], 1.0, a[1] / a[0], a[2] / a[0])
    return sos


def _cascade_state_space(sos: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """State-space (A, B, C, D) of a cascade of transposed direct-form II biquads.

    Section state (s1, s2): y = b0 u + s1; s1' = (b1 - a1 b0) u - a1 s1 + s2;
    s2' = (b2 - a2 b0) u - a2 s1. The state order is the sections' (s1, s2) in cascade order,
    the same layout as scipy's sosfilt `zi`.
    """
    A = np.zeros((0, 0))
    B = np.zeros(0)
    C = np.zeros(0)
    D = 1.0
    for b0, b1, b2, _, a1, a2 in sos:
        As = np.array([[-a1, 1.0], [-a2, 0.0]])
        Bs = np.array([b1 - a1 * b0, b2 - a2 * b0])
        Cs = np.array([1.0, 0.0])
        n = A.shape[0]
        # series: previous output y_prev = C x + D u feeds this section
        A_new = np.zeros((n + 2, n + 2))
        A_new[:n, :n] = A
        A_new[n:, :n] = np.outer(Bs, C)
        A_new[n:, n:] = As
        B = np.concatenate([B, Bs * D])
        C = np.concatenate([b0 * C, Cs])
        D = b0 * D
        A = A_new
    return A, B, C, D


class WkFilter:
    """Streaming digital ISO 2631-1 Wk filter (vertical, seated) at a fixed sample rate.

    Feed consecutive chunks of acceleration of any length to `process`; the filter keeps its
    state between calls, so chunked processing equals processing the whole record at once (to
    round-off). It starts from rest: the 0.4 Hz band limit takes a few seconds to settle.

    Args:
        fs_hz: sample rate, Hz, >= `MIN_SAMPLE_RATE_HZ` (500 Hz).
        params: the filter constants; the standard's by default.

    Raises:
        ConfigError: `fs_hz` is not finite or below `MIN_SAMPLE_RATE_HZ`.
    """

    BLOCK = 128  # samples per block of the exact block recursion (a speed knob only)

    def __init__(self, fs_hz: float, params: WkParams = WK) -> None:
        self.fs_hz = _check_fs(fs_hz)
        self.sos = wk_biquads(self.fs_hz, params)
        A, B, C, D = _cascade_state_space(self.sos)
        L = self.BLOCK
        n = A.shape[0]
        powers = np.empty((L + 1, n, n))  # A^0 .. A^L
        powers[0] = np.eye(n)
        for k in range(1, L + 1):
            powers[k] = A @ powers[k - 1]
        markov = np.empty(L)  # impulse response h[0] = D, h[k] = C A^(k-1) B
        markov[0] = D
        markov[1:] = np.einsum("j,kjl,l->k", C, powers[: L - 1], B)
        idx = np.arange(L)
        lag = idx[:, None] - idx[None, :]
        self._toeplitz = np.where(lag >= 0, markov[np.clip(lag, 0, L - 1)], 0.0)  # (L, L)
        self._observe = np.einsum("j,kjl->kl", C, powers[:L])  # (L, n): rows C A^k
        self._gamma = np.einsum("kjl,l->jk", powers[L - 1 :: -1][:L], B)  # (n, L): A^(L-1-k) B
        self._powers = powers
        self._state = np.zeros(n)

    def process(self, x: np.ndarray) -> np.ndarray:
        """Weight the next chunk of acceleration; returns a_wk for the same samples, m/s^2.

        Args:
            x: 1-D finite acceleration samples, m/s^2, consecutive with the previous chunk.

        Raises:
            ConfigError: `x` is not 1-D or holds a non-finite value (the state is unchanged).
        """
        u = _as_signal("x", x, allow_empty=True)
        L = self.BLOCK
        m, r = divmod(u.size, L)
        out = np.empty(u.size)
        z = self._state
        if m:
            U = u[: m * L].reshape(m, L)
            forcing = U @ self._gamma.T  # (m, n)
            phi = self._powers[L]
            Z = np.empty((m, z.size))
            for j in range(m):  # one 8x8 step per block, not per sample
                Z[j] = z
                z = phi @ z + forcing[j]
            out[: m * L] = (Z @ self._observe.T + U @ self._toeplitz.T).ravel()
        if r:
            ur = u[m * L :]
            out[m * L :] = self._observe[:r] @ z + self._toeplitz[:r, :r] @ ur
            z = self._powers[r] @ z + self._gamma[:, L - r :] @ ur
        self._state = np.array(z, dtype=float)
        return out


def wk_filter(signal: np.ndarray, fs_hz: float) -> np.ndarray:
    """Wk-weighted acceleration a_wk(t) of a whole record, m/s^2 (ISO 2631-1 clause 6.4).

    One-shot form of `WkFilter`: starts from rest.

    Args:
        signal: 1-D finite acceleration samples, m/s^2.
        fs_hz: sample rate, Hz, >= `MIN_SAMPLE_RATE_HZ`.

    Raises:
        ConfigError: `signal` is not 1-D and finite, or `fs_hz` is out of range.
    """
    _as_signal("signal", signal, allow_empty=True)
    return WkFilter(fs_hz).process(np.asarray(signal, dtype=float))


# ---------------------------------------------------------------------------------------------
# Metrics
# ---------------------------------------------------------------------------------------------


def _as_signal(field: str, x: np.ndarray, *, allow_empty: bool = False) -> np.ndarray:
    try:
        arr = np.asarray(x, dtype=float)
    except (TypeError, ValueError) as err:
        raise ConfigError(f"{field}: must be a 1-D array of numbers, got {type(x).__name__}") \
            from err
    require(arr.ndim == 1, field, "a 1-D array", f"shape {arr.shape}")
    require(allow_empty or arr.size > 0, field, "non-empty", "an empty array")
    require(bool(np.all(np.isfinite(arr))), field, "finite everywhere",
            "an array with NaN or inf")
    return arr


def weighted_rms(a_w_signal: np.ndarray) -> float:
    """Frequency-weighted r.m.s. acceleration a_w = sqrt(mean(a_wk^2)), m/s^2.

    ISO 2631-1:1997 clause 6.1, eq. (1). The input is already Wk-weighted (see `wk_filter`).

    Raises:
        ConfigError: `a_w_signal` is empty, not 1-D or not finite.
    """
    a = _as_signal("a_w_signal", a_w_signal)
    return float(np.sqrt(np.mean(a * a)))


def vdv(a_w_signal: np.ndarray, fs_hz: float) -> float:
    """Vibration dose value VDV = (integral of a_wk^4 dt)^(1/4), m/s^1.75.

    ISO 2631-1:1997 clause 6.3.2, eq. (5); the integral is the rectangle sum over samples.
    There is no division by the duration: VDV grows as T^(1/4) for steady vibration.

    Args:
        a_w_signal: Wk-weighted acceleration, m/s^2.
        fs_hz: sample rate, Hz, > 0.

    Raises:
        ConfigError: the signal is empty, not 1-D or not finite, or `fs_hz` is not > 0.
    """
    a = _as_signal("a_w_signal", a_w_signal)
    require_finite_positive("fs_hz", fs_hz)
    a2 = a * a
    return float((np.sum(a2 * a2) / fs_hz) ** 0.25)


def a8(a_w: float, duration_s: float) -> float:
    """Daily vibration exposure A(8) = k a_w sqrt(T / 8 h), m/s^2, with k = 1 (vertical).

    EU directive 2002/44/EC annex A (ISO 2631-1:1997 Annex B, health): exposure action
    value 0.5 m/s^2, limit value 1.15 m/s^2.

    Args:
        a_w: weighted r.m.s. acceleration over the exposure, m/s^2, >= 0.
        duration_s: daily exposure duration T, s, >= 0.

    Raises:
        ConfigError: an argument is not a finite number >= 0.
    """
    require_finite("a_w", a_w)
    require(a_w >= 0.0, "a_w", "a finite number >= 0", a_w)
    require_finite("duration_s", duration_s)
    require(duration_s >= 0.0, "duration_s", "a finite number >= 0", duration_s)
    return float(a_w) * math.sqrt(float(duration_s) / EIGHT_HOURS_S)


def ride_figures(seat_accel: np.ndarray, floor_accel: np.ndarray, fs_hz: float,
                 late: slice | np.ndarray) -> dict[str, float]:
    """The comfort figures of a run: seat and floor a_w, seat VDV, SEAT % and seat A(8).

    SEAT % = a_w(seat) / a_w(floor) * 100, both Wk-weighted (van Niekerk et al. 2003): the
    seat's effective amplitude transmissibility on the r.m.s. basis (ISO 10326-1 style);
    below 100 the seat isolates, above it amplifies.

    Both signals are Wk-filtered whole (the filter starts from rest at their first sample)
    and judged over `late` (a slice or boolean mask: the run after its settling time), so
    the plant's truth (`scenario.plant_metrics`) and a field log (`seat-log summarize`) give
    their figures the same way. SEAT % is NaN when the floor's a_w is 0.
    """
    seat_w = wk_filter(seat_accel, fs_hz)[late]
    floor_w = wk_filter(floor_accel, fs_hz)[late]
    seat_aw, floor_aw = weighted_rms(seat_w), weighted_rms(floor_w)
    return {
        "seat_aw_mps2": seat_aw,
        "floor_aw_mps2": floor_aw,
        "seat_vdv": vdv(seat_w, fs_hz),
        "seat_percent": 100.0 * seat_aw / floor_aw if floor_aw > 0 else float("nan"),
        "seat_a8_mps2": a8(seat_aw, seat_w.size / fs_hz),
    }


COMFORT_BAND_LIMITS_MPS2 = (0.315, 0.561, 0.894, 1.414, 2.236)
"""Upper a_w limits of the comfort labels, m/s^2.

ISO 2631-1:1997 Annex C.2.3 gives overlapping ranges (< 0.315; 0.315-0.63; 0.5-1; 0.8-1.6;
1.25-2.5; > 2). To return one label, each overlap is split at its geometric centre:
sqrt(0.5*0.63), sqrt(0.8*1), sqrt(1.25*1.6), sqrt(2*2.5). This split is a choice of this
project, not a number of the standard.
"""

COMFORT_BAND_LABELS = (
    "not uncomfortable",
    "a little uncomfortable",
    "fairly uncomfortable",
    "uncomfortable",
    "very uncomfortable",
    "extremely uncomfortable",
)
"""ISO 2631-1:1997 Annex C.2.3 labels, lowest a_w first."""


def comfort_band(a_w: float) -> str:
    """The ISO 2631-1 Annex C comfort label of a weighted r.m.s. acceleration a_w, m/s^2.

    The standard's ranges overlap; see `COMFORT_BAND_LIMITS_MPS2` for where this function
    splits them. A value on a limit belongs to the higher band.

    Raises:
        ConfigError: `a_w` is not a finite number >= 0.
    """
    require_finite("a_w", a_w)
    require(a_w >= 0.0, "a_w", "a finite number >= 0", a_w)
    for limit, label in zip(COMFORT_BAND_LIMITS_MPS2, COMFORT_BAND_LABELS, strict=False):
        if a_w < limit:
            return label
    return COMFORT_BAND_LABELS[-1]


class ComfortAccumulator:
    """Running ISO 2631-1 totals of a stream of unweighted vertical acceleration.

    `update` weights each chunk with its own `WkFilter` and adds to the sums of a_wk^2 and
    a_wk^4, so the field logger can feed it minute by minute and read `a_w`, `vdv`,
    `duration_s`, `peak_mps2` and `crest_factor` at any time. `reset_totals` starts a new
    summary period (say, the next minute) while keeping the filter state, so a new period does
    not see the filter's start-up transient again.

    Args:
        fs_hz: sample rate, Hz, >= `MIN_SAMPLE_RATE_HZ`.

    Raises:
        ConfigError: `fs_hz` is out of range.
    """

    def __init__(self, fs_hz: float) -> None:
        self._filter = WkFilter(fs_hz)
        self.fs_hz = self._filter.fs_hz
        self.reset_totals()

    def reset_totals(self) -> None:
        """Zero the sums, the sample count and the peak; keep the Wk filter state."""
        self._count = 0
        self._sum_sq = 0.0
        self._sum_4 = 0.0
        self._peak = 0.0

    def update(self, samples: np.ndarray) -> None:
        """Add the next chunk of unweighted acceleration samples, m/s^2.

        Raises:
            ConfigError: `samples` is not 1-D or not finite (nothing is added).
        """
        a = self._filter.process(_as_signal("samples", samples, allow_empty=True))
        if a.size == 0:
            return
        a2 = a * a
        self._count += a.size
        self._sum_sq += float(np.sum(a2))
        self._sum_4 += float(np.sum(a2 * a2))
        self._peak = max(self._peak, float(np.max(np.abs(a))))

    @property
    def duration_s(self) -> float:
        """Duration of the samples added since the last reset, s."""
        return self._count / self.fs_hz

    @property
    def a_w(self) -> float:
        """Weighted r.m.s. acceleration since the last reset, m/s^2 (0 before any sample)."""
        return math.sqrt(self._sum_sq / self._count) if self._count else 0.0

    @property
    def vdv(self) -> float:
        """Vibration dose value since the last reset, m/s^1.75 (clause 6.3.2)."""
        return (self._sum_4 / self.fs_hz) ** 0.25

    @property
    def peak_mps2(self) -> float:
        """Largest |a_wk| since the last reset, m/s^2."""
        return self._peak

    @property
    def crest_factor(self) -> float:
        """Peak / a_w (clause 6.2.1: the basic r.m.s. method suffices up to 9); 0 if no data."""
        a_w = self.a_w
        return self._peak / a_w if a_w > 0.0 else 0.0
