"""The closed loop in one process: the firmware's ControllerApp on the truck, and the CLI."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

from firmware_py.core.controllers import ControllerKind
from firmware_py.core.safety import SafetyParams
from plant_emulator.closed_loop import run_closed_loop
from plant_emulator.physics.sensors import SensorParams
from plant_emulator.scenario import Scenario
from plant_emulator.sim_cli import main

# The paper's truck: these figures are pinned on it (the credible truck: tests/test_vehicle.py)
ROAD = Scenario(road="iso", road_class="C", speed_kmh=60.0, duration_s=6.0, vehicle="paper")


@pytest.fixture(scope="module")
def runs() -> dict[ControllerKind, dict[str, float]]:
    return {k: run_closed_loop(ROAD, k).metrics
            for k in (ControllerKind.PASSIVE, ControllerKind.SKYHOOK, ControllerKind.SMC_QFT)}


def test_active_seats_beat_the_passive_seat(runs) -> None:
    passive = runs[ControllerKind.PASSIVE]["seat_percent"]
    assert runs[ControllerKind.SMC_QFT]["seat_percent"] < 0.8 * passive
    assert runs[ControllerKind.SKYHOOK]["seat_percent"] < passive
    assert runs[ControllerKind.SMC_QFT]["seat_percent"] <= 35.0  # the goal, class C


def test_no_end_stop_hit_and_the_floor_is_the_same(runs) -> None:
    for m in runs.values():
        assert m["endstop_hits"] == 0
    floors = [m["floor_aw_mps2"] for m in runs.values()]
    assert max(floors) < 1.1 * min(floors)  # the seat barely moves the cab


def test_passive_seat_uses_no_actuator(runs) -> None:
    m = runs[ControllerKind.PASSIVE]
    assert m["force_peak_n"] == 0.0 and m["spool_total_variation_m_per_s"] == 0.0


def test_command_delay_costs_isolation() -> None:
    """The real-time bus delay is not free: 0.9 ms of it loses part of the isolation."""
    short = Scenario(duration_s=4.0, vehicle="paper")
    now = run_closed_loop(short, ControllerKind.SMC_QFT).metrics["seat_percent"]
    late = run_closed_loop(short, ControllerKind.SMC_QFT,
                           command_delay_s=0.9e-3).metrics["seat_percent"]
    assert late > now


def test_paper_sine_reference_is_tracked() -> None:
    """On a flat road the SMC+QFT seat follows x_hd = 0.05 sin(pi t) (section 7) through the
    hydraulics and the estimator: to 2 mm with noise-free sensors. With the accelerometer's
    0.05 m/s^2 of noise the integrated base estimate wanders by about a centimetre over
    seconds (what an inertial estimate gives up), and the absolute tracking with it."""
    flat = Scenario(road="flat", reference="paper_sine", duration_s=4.0, vehicle="paper")
    # noise-free channels repeat their bits, which the frozen-sensor check rightly calls stuck
    no_frozen_check = SafetyParams(frozen_sensor_cycles=10**9)
    ideal = run_closed_loop(flat, ControllerKind.SMC_QFT, sensors=SensorParams.ideal(),
                            safety=no_frozen_check)
    assert ideal.metrics["tracking_error_rms_m"] < 0.002
    noisy = run_closed_loop(flat, ControllerKind.SMC_QFT)
    assert noisy.metrics["tracking_error_rms_m"] < 0.03


def test_run_cli_writes_metrics_and_plots(tmp_path: Path, capsys) -> None:
    rc = main(["run", "--controller", "skyhook", "--duration", "2", "--out", str(tmp_path)])
    assert rc == 0
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert {"seat_aw_mps2", "floor_aw_mps2", "seat_vdv", "seat_percent", "force_peak_n",
            "force_rms_n", "stroke_peak_m", "endstop_hits", "spool_total_variation_m_per_s",
            "tracking_error_rms_m"} <= set(m)
    assert (tmp_path / "spectra.png").stat().st_size > 10_000
    assert "seat_percent" in capsys.readouterr().out


def test_sweep_cli_writes_csv_and_figure(tmp_path: Path) -> None:
    rc = main(["sweep", "--out", str(tmp_path), "--controllers", "passive,smc_qft",
               "--road-classes", "B", "--speeds", "60", "--masses", "75",
               "--duration", "2", "--jobs", "2"])
    assert rc == 0
    rows = list(csv.DictReader(open(tmp_path / "sweep.csv")))  # noqa: SIM115
    assert [r["controller"] for r in rows] == ["passive", "smc_qft"]
    assert (tmp_path / "sweep.png").exists()


def test_bad_scenario_names_the_field(tmp_path: Path, capsys) -> None:
    assert main(["run", "--driver-mass", "-5", "--out", str(tmp_path)]) == 2
    assert "driver_mass_kg" in capsys.readouterr().err


@pytest.mark.parametrize("vehicle", ["truck", "paper"])
def test_run_cli_runs_both_vehicles(tmp_path: Path, vehicle: str) -> None:
    rc = main(["run", "--controller", "smc_qft", "--vehicle", vehicle, "--duration", "1.5",
               "--out", str(tmp_path)])
    assert rc == 0
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert m["endstop_hits"] == 0 and m["tyre_liftoffs"] == 0
