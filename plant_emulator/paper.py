"""The paper's own simulation (sections 8 and 9), reproduced: SMC alone against SMC + "QFT".

Both runs use the same `firmware_py.core.smc.SlidingModeLaw` objects the firmware runs, at the
paper's 1 kHz, on the force-level seat model of eq. 1/25 (`plant_emulator.physics.seat`)
integrated by RK4 at 10 substeps per period with the force held over each period.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from firmware_py.core.controllers import SineReference
from firmware_py.core.errors import require, require_finite, require_finite_positive
from firmware_py.core.smc import (
    BoundaryLayer,
    LayerKind,
    LinearSpringModel,
    MassBounds,
    SlidingGains,
    SlidingModeLaw,
)
from firmware_py.runtime.timing import CONTROL_PERIOD_S
from plant_emulator.physics.road import PaperSineRoad
from plant_emulator.physics.seat import SeatParams, base_motion_grid, rk4_hold


@dataclass(frozen=True, slots=True)
class PaperCase:
    """Every value of sections 7-9 (defaults are the paper's)."""

    seat: SeatParams = field(default_factory=SeatParams)  # 70 kg, k_h = 100 N/m, linear
    masses: MassBounds = field(default_factory=MassBounds)  # 50-100 kg
    sprung_position_bound_m: float = 0.3  # x_s in [-0.3, 0.3] m
    gains: SlidingGains = field(default_factory=SlidingGains)  # lambda 20, eta 0.1, alpha 0
    phi_initial: float = 0.1  # section 9: "initial boundary layer thickness of 0.1"
    desired_amplitude_m: float = 0.05  # section 7: B
    desired_frequency_hz: float = 0.5  # section 7: omega_d = 2 pi 0.5 rad/s, i.e. sin(pi t)
    initial_position_m: float = 0.1  # section 8
    initial_velocity_mps: float = 1.0  # section 8
    base_amplitude_m: float = 0.3  # section 7: A
    duration_s: float = 10.0
    period_s: float = CONTROL_PERIOD_S  # section 8: 1 kHz, the firmware's own period
    substeps: int = 10  # RK4 steps per control period (0.1 ms)
    sprung_estimate_rule: str = "paper"

    def __post_init__(self) -> None:
        require_finite_positive("sprung_position_bound_m", self.sprung_position_bound_m)
        require_finite_positive("phi_initial", self.phi_initial)
        require_finite("desired_amplitude_m", self.desired_amplitude_m)
        require_finite_positive("desired_frequency_hz", self.desired_frequency_hz)
        require_finite("initial_position_m", self.initial_position_m)
        require_finite("initial_velocity_mps", self.initial_velocity_mps)
        require_finite("base_amplitude_m", self.base_amplitude_m)
        require_finite_positive("duration_s", self.duration_s)
        require_finite_positive("period_s", self.period_s)
        require(self.substeps >= 1, "substeps", ">= 1", self.substeps)

    def model(self) -> LinearSpringModel:
        return LinearSpringModel(
            masses=self.masses,
            spring_n_per_m=self.seat.spring_n_per_m,
            sprung_position_min_m=-self.sprung_position_bound_m,
            sprung_position_max_m=self.sprung_position_bound_m,
            sprung_estimate_rule=self.sprung_estimate_rule,
        )

    def reference(self) -> SineReference:
        """x_hd = B sin(omega_d t): the firmware's own sine reference, the paper's B and omega_d."""
        return SineReference(self.desired_amplitude_m, self.desired_frequency_hz)


@dataclass
class Trace:
    """One run's time series (all numpy arrays of one length, one sample per control period)."""

    t: np.ndarray
    position_m: np.ndarray
    desired_m: np.ndarray
    force_n: np.ndarray
    s: np.ndarray
    phi: np.ndarray
    k: np.ndarray
    k_bar: np.ndarray

    @property
    def error_m(self) -> np.ndarray:
        return self.position_m - self.desired_m


def simulate(case: PaperCase, kind: LayerKind) -> Trace:
    """Run one controller on the paper case; sample n holds the state at t_n and U_n."""
    if kind is LayerKind.SIGN:
        layer = BoundaryLayer(kind=LayerKind.SIGN)
    else:
        layer = BoundaryLayer(kind=kind, phi_initial=case.phi_initial)
    law = SlidingModeLaw(case.model(), case.masses, case.gains, layer)
    n = int(round(case.duration_s / case.period_s))
    out = {name: np.empty(n) for name in ("t", "x", "xd", "u", "s", "phi", "k", "kb")}
    base = base_motion_grid(PaperSineRoad(amplitude_m=case.base_amplitude_m).motion, n,
                            case.period_s, case.substeps)
    x = (case.initial_position_m, case.initial_velocity_mps)
    reference = case.reference()
    for i in range(n):
        t = i * case.period_s
        ref = reference.at(t)
        force, diag = law.step(x[0], x[1], ref, case.period_s)
        out["t"][i], out["x"][i], out["xd"][i], out["u"][i] = t, x[0], ref.position_m, force
        out["s"][i], out["phi"][i], out["k"][i], out["kb"][i] = diag.s, diag.phi, diag.k, diag.k_bar
        x = rk4_hold(t, x, force, base[i], case.seat, case.period_s, case.substeps)
    return Trace(out["t"], out["x"], out["xd"], out["u"], out["s"], out["phi"], out["k"], out["kb"])


def metrics(trace: Trace, settle_s: float = 1.0) -> dict[str, float]:
    """The issue's figures: tracking and force over t >= settle_s, peaks and phi over the run."""
    late = trace.t >= settle_s
    err = trace.error_m[late]
    force = trace.force_n[late]
    duration = float(trace.t[late][-1] - trace.t[late][0]) if late.sum() > 1 else float("nan")
    signs = np.sign(trace.s[late])
    signs = signs[signs != 0]
    has_layer = bool(np.any(trace.phi > 0))
    return {
        "tracking_error_rms_m": float(np.sqrt(np.mean(err**2))),
        "tracking_error_max_m": float(np.max(np.abs(err))),
        "force_rms_n": float(np.sqrt(np.mean(force**2))),
        "force_total_variation_n_per_s": float(np.sum(np.abs(np.diff(force))) / duration),
        "s_sign_changes": int(np.count_nonzero(np.diff(signs))),
        "force_peak_n": float(np.max(np.abs(trace.force_n))),
        "phi_min_m": float(np.min(trace.phi)) if has_layer else 0.0,
        "phi_max_m": float(np.max(trace.phi)) if has_layer else 0.0,
    }


def run_paper(case: PaperCase) -> tuple[dict[str, Trace], dict[str, dict[str, float]]]:
    """Section 8 (SMC, sgn) and section 9 (SMC + time-varying layer) on the same case."""
    traces = {
        "smc": simulate(case, LayerKind.SIGN),
        "smc_qft": simulate(case, LayerKind.TIME_VARYING),
    }
    return traces, {name: metrics(tr) for name, tr in traces.items()}


def markdown_table(results: dict[str, dict[str, float]]) -> str:
    """The metrics as a Markdown table, one column per controller."""
    names = list(results)
    keys = list(next(iter(results.values())))
    lines = ["| metric | " + " | ".join(names) + " |", "|---|" + "---:|" * len(names)]
    for key in keys:
        cells = []
        for name in names:
            v = results[name][key]
            cells.append(f"{v:d}" if isinstance(v, int) else f"{v:.4g}")
        lines.append(f"| {key} | " + " | ".join(cells) + " |")
    return "\n".join(lines)
