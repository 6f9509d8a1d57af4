"""The paper's simulation (sections 8-9) end to end: what Fig. 3-12 show, as numbers."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from firmware_py.core.smc import LayerKind
from plant_emulator.paper import PaperCase, metrics, run_paper, simulate
from plant_emulator.physics.road import paper_base_motion
from plant_emulator.physics.seat import SeatParams, base_motion_grid, rk4_hold
from plant_emulator.sim_cli import main


@pytest.fixture(scope="module")
def paper_run():
    return run_paper(PaperCase())


def test_both_track_the_desired_motion(paper_run) -> None:
    _, m = paper_run
    assert m["smc"]["tracking_error_max_m"] < 0.005
    assert m["smc_qft"]["tracking_error_max_m"] < 0.005


def test_smc_chatters_and_qft_does_not(paper_run) -> None:
    _, m = paper_run
    tv_smc = m["smc"]["force_total_variation_n_per_s"]
    tv_qft = m["smc_qft"]["force_total_variation_n_per_s"]
    assert tv_smc > 100.0 * tv_qft  # at least two orders of magnitude
    assert m["smc"]["s_sign_changes"] > 1000  # switching every few periods
    assert m["smc_qft"]["s_sign_changes"] < 20


def test_qft_needs_less_force(paper_run) -> None:
    _, m = paper_run
    assert m["smc_qft"]["force_rms_n"] < 0.5 * m["smc"]["force_rms_n"]


def test_qft_error_within_layer_bound_once_inside(paper_run) -> None:
    traces, _ = paper_run
    tr = traces["smc_qft"]
    inside = np.abs(tr.s) <= tr.phi
    first = int(np.argmax(inside))
    assert inside[first:].all(), "s left the boundary layer after reaching it"
    # |s| <= phi  =>  |x_err| <= phi/lambda after the first-order filter settles (1/lambda = 50 ms)
    settle = first + int(5 * (1 / 20.0) / 1e-3)
    assert np.all(np.abs(tr.error_m[settle:]) <= tr.phi[settle:] / 20.0)


def test_time_varying_layer_actually_varies(paper_run) -> None:
    _, m = paper_run
    assert m["smc_qft"]["phi_min_m"] == pytest.approx(0.1)
    assert m["smc_qft"]["phi_max_m"] > 0.15


def test_fixed_layer_is_the_usual_alternative() -> None:
    case = PaperCase(duration_s=3.0)
    fixed = metrics(simulate(case, LayerKind.FIXED))
    assert fixed["phi_min_m"] == fixed["phi_max_m"] == pytest.approx(0.1)
    assert fixed["s_sign_changes"] < 20


def test_seat_model_integrator_converges() -> None:
    """RK4 at 10 substeps equals 40 substeps to well below the tracking errors of interest."""
    params = SeatParams()
    x10 = x40 = (0.1, 1.0)
    grid10 = base_motion_grid(paper_base_motion, 500, 1e-3, 10)
    grid40 = base_motion_grid(paper_base_motion, 500, 1e-3, 40)
    for i in range(500):
        t = i * 1e-3
        force = 50.0 * math.sin(3.0 * t)
        x10 = rk4_hold(t, x10, force, grid10[i], params, 1e-3, 10)
        x40 = rk4_hold(t, x40, force, grid40[i], params, 1e-3, 40)
    assert x10[0] == pytest.approx(x40[0], abs=1e-7)


def test_base_motion_derivative() -> None:
    for t in (0.13, 1.37, 4.2):
        h = 1e-7
        num = (paper_base_motion(t + h)[0] - paper_base_motion(t - h)[0]) / (2 * h)
        assert paper_base_motion(t)[1] == pytest.approx(num, rel=1e-4, abs=1e-6)


def test_cli_writes_metrics(tmp_path, capsys) -> None:
    rc = main(["paper", "--out", str(tmp_path), "--duration", "2", "--no-figures"])
    assert rc == 0
    data = json.loads((tmp_path / "metrics.json").read_text())
    assert set(data) == {"smc", "smc_qft"}
    assert "force_total_variation_n_per_s" in data["smc_qft"]
    assert "| tracking_error_rms_m |" in capsys.readouterr().out


def test_cli_names_the_bad_field(tmp_path, capsys) -> None:
    rc = main(["paper", "--out", str(tmp_path), "--mass-min", "120", "--no-figures"])
    assert rc == 2
    assert "mass_min_kg" in capsys.readouterr().err
