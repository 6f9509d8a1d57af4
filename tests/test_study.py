"""Studies (plant_emulator.study): scenario sets, the Dask engine on a 2-worker LocalCluster,
resume, determinism, a killed worker, failed runs, interrupts, and a tuned TOML the firmware
loads. Runs are 1 s of simulated time (about 0.15 s each) to keep the module near 30 s."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time

import pytest

pytest.importorskip("distributed")
pytest.importorskip("optuna")

import psutil  # noqa: E402  (a dependency of distributed)
from distributed import LocalCluster  # noqa: E402

from firmware_py.core.controllers import ControllerKind  # noqa: E402
from firmware_py.core.errors import ConfigError  # noqa: E402
from firmware_py.runtime.config import load_config  # noqa: E402
from plant_emulator.sim_cli import main  # noqa: E402
from plant_emulator.study.dataset import RunDataset  # noqa: E402
from plant_emulator.study.engine import Engine  # noqa: E402
from plant_emulator.study.runs import METRICS, RunSpec, execute_run  # noqa: E402
from plant_emulator.study.sets import load_set, parse_set, shipped_sets  # noqa: E402
from plant_emulator.study.space import space_for  # noqa: E402
from plant_emulator.study.tune import Objective, tune  # noqa: E402

SMALL = {"name": "small", "seed": 11, "runs": 4, "duration_s": 1.0,
         "driver_mass_kg": {"uniform": [50.0, 120.0]},
         "road_class": {"choices": ["B", "C", "D", "E"]}, "speed_kmh": {"uniform": [30.0, 90.0]},
         "command_delay_s": {"uniform": [0.0, 0.001]},
         "accel_noise_mps2": {"uniform": [0.02, 0.1]}, "accel_bias_mps2": {"normal": [0.0, 0.05]},
         "plant_error": {"truck.sprung_mass_kg": 0.15, "truck.seat_damping_ns_per_m": 0.3}}


def small_specs(kind: str = "smc_qft", runs: int = 4) -> list[RunSpec]:
    return [RunSpec(d, kind) for d in parse_set({**SMALL, "runs": runs}).draws()]


def figures(row: dict) -> tuple:
    return tuple(row[k] for k in METRICS)


@pytest.fixture(scope="module")
def cluster():
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=None, silence_logs=50) as c:
        yield c


@pytest.fixture
def engine(cluster):
    with Engine(scheduler=cluster.scheduler_address, progress=False) as e:
        e.open()
        e.client.wait_for_workers(2, timeout=30)
        yield e


@pytest.fixture(scope="module")
def reference() -> dict[str, dict]:
    """The small set's rows run here, in this process, one after the other."""
    return {s.run_id: execute_run(s) for s in small_specs()}


# --- scenario sets -------------------------------------------------------------------------------
@pytest.mark.parametrize(("change", "named"), [
    ({"driver_mas_kg": 70.0}, "driver_mas_kg: unknown field"),
    ({"driver_mass_kg": {"uniform": [120.0, 50.0]}}, "driver_mass_kg: uniform"),
    ({"driver_mass_kg": {"gauss": [70.0, 5.0]}}, "driver_mass_kg"),
    ({"road_class": {"choices": ["B", "J"]}}, "road_class"),
    ({"road": "flat"}, "road"),
    ({"command_delay_s": {"uniform": [0.0, 0.002]}}, "command_delay_s"),
    ({"command_delay_s": 0.001}, "command_delay_s"),
    ({"vehicle": "bus"}, "vehicle: must be one of"),
    # a field of the paper's truck named on the credible one
    ({"vehicle": "truck"}, "truck.sprung_mass_kg: unknown field for the truck vehicle"),
    ({"runs": 0}, "runs"),
    ({"plant_error": {"truck.seat_mass_kg": 0.1}}, "[plant_error] truck.seat_mass_kg"),
    ({"plant_error": {"truck.sprung_mass_kg": 0.9}}, "[plant_error] truck.sprung_mass_kg"),
])
def test_a_wrong_set_field_is_named(change, named) -> None:
    with pytest.raises(ConfigError, match=named.replace("[", r"\[").replace("]", r"\]")):
        parse_set({**SMALL, **change})


def test_an_event_road_needs_the_seconds_after_it() -> None:
    with pytest.raises(ConfigError, match="duration_s"):
        parse_set({**SMALL, "road": "bump", "duration_s": 2.0}).draws()
    assert parse_set({**SMALL, "road": "bump", "duration_s": 3.0}).draws()


def test_shipped_sets_load_and_describe_the_issue_ranges() -> None:
    assert {"robustness", "tuning"} <= set(shipped_sets())
    s = load_set("robustness")
    draws = s.draws()
    assert len(draws) == s.runs == 200
    masses = [d.driver_mass_kg for d in draws]
    assert 50.0 <= min(masses) < 60.0 and 110.0 < max(masses) <= 120.0
    assert {d.road for d in draws} == {"iso", "bump", "pothole"}
    assert {d.road_class for d in draws} == {"B", "C", "D", "E"}
    assert all(0.0 <= d.command_delay_s < 1e-3 for d in draws)


def test_draws_depend_on_seed_and_index_only() -> None:
    a = parse_set(SMALL).draws()
    assert parse_set(SMALL).draws() == a
    assert parse_set({**SMALL, "runs": 9}).draws()[:4] == a  # more runs: the first ones stay
    other = parse_set({**SMALL, "speed_kmh": 50.0}).draws()  # one field fixed: others stay
    assert [d.driver_mass_kg for d in other] == [d.driver_mass_kg for d in a]
    assert parse_set({**SMALL, "seed": 12}).draws() != a


def test_a_grid_shares_its_random_draws() -> None:
    s = parse_set({**SMALL, "runs": 2, "road_class": {"grid": ["B", "D"]}})
    draws = s.draws()
    assert len(s) == len(draws) == 4
    assert [d.road_class for d in draws] == ["B", "D", "B", "D"]
    assert draws[0].driver_mass_kg == draws[1].driver_mass_kg != draws[2].driver_mass_kg
    assert draws[0].scenario_seed == draws[1].scenario_seed


def test_run_identity_is_the_description_not_the_provenance() -> None:
    spec = small_specs()[0]
    same = RunSpec(spec.draw, spec.controller, trial=7, label="x")
    assert same.run_id == spec.run_id
    assert RunSpec(spec.draw, "skyhook").run_id != spec.run_id
    assert RunSpec(spec.draw, spec.controller, '{"gains":{"eta_mps2":0.2}}').run_id != spec.run_id


# --- the engine ----------------------------------------------------------------------------------
def test_same_results_whatever_the_number_of_workers(engine, reference) -> None:
    rows = engine.run(small_specs())
    assert set(rows) == set(reference)
    assert {r["worker"] for r in rows.values()} != {reference[next(iter(reference))]["worker"]}
    for run_id, row in rows.items():
        assert row["status"] == "ok"
        assert figures(row) == figures(reference[run_id])  # bit for bit


def test_an_interrupted_study_resumes_without_repeating(engine, reference, tmp_path) -> None:
    specs = small_specs()
    dataset = RunDataset(tmp_path / "runs")
    seen = 0
    with pytest.raises(KeyboardInterrupt):
        for _ in engine.stream(specs, dataset):
            seen += 1
            if seen == 2:
                raise KeyboardInterrupt  # as Ctrl-C would, in the study's process
    stored = RunDataset(tmp_path / "runs")  # what a new process finds on disk
    assert len(stored) >= 2
    rows = engine.run(specs, stored)
    assert engine.counts["reused"] == len(RunDataset(tmp_path / "runs")) - engine.counts["ran"]
    assert engine.counts["ran"] == len(specs) - engine.counts["reused"] <= 2
    assert {k: figures(v) for k, v in rows.items()} == {k: figures(v)
                                                       for k, v in reference.items()}
    assert len(RunDataset(tmp_path / "runs")) == len(specs)


def test_a_killed_worker_loses_only_its_run(engine, reference, cluster) -> None:
    client = engine.client
    pids = client.run(os.getpid)
    killed: list[int] = []

    def kill_one_busy_worker() -> None:
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline and not killed:
            for addr, keys in client.processing().items():
                if keys and addr in pids:
                    os.kill(pids[addr], signal.SIGKILL)
                    killed.append(pids[addr])
                    return
            time.sleep(0.005)

    specs = small_specs(runs=6)
    killer = threading.Thread(target=kill_one_busy_worker)
    killer.start()
    rows = engine.run(specs)
    killer.join()
    assert killed, "no worker was busy"
    assert not psutil.pid_exists(killed[0]) or psutil.Process(
        killed[0]).status() == psutil.STATUS_ZOMBIE
    assert len(rows) == 6 and all(r["status"] == "ok" for r in rows.values())
    for run_id, row in rows.items():
        if run_id in reference:
            assert figures(row) == figures(reference[run_id])
    client.wait_for_workers(2, timeout=30)  # the nanny restarted it


def test_a_failed_run_is_recorded_with_its_scenario(engine, tmp_path) -> None:
    draw = small_specs()[0].draw
    diverges = RunSpec(draw, "smc_qft", plant_values=(("hydraulics.bulk_modulus_pa", 1e14),))
    refused = RunSpec(draw, "smc_qft", '{"gains":{"lambda_per_s":-1.0}}')
    fine = RunSpec(draw, "passive")
    dataset = RunDataset(tmp_path / "runs")
    rows = engine.run([diverges, refused, fine], dataset)
    assert rows[diverges.run_id]["status"] == "failed"
    assert rows[diverges.run_id]["error"].startswith("PlantDivergedError")
    assert "lambda_per_s" in rows[refused.run_id]["error"]
    assert rows[fine.run_id]["status"] == "ok"
    stored = RunDataset(tmp_path / "runs").rows[diverges.run_id]
    assert stored["driver_mass_kg"] == draw.driver_mass_kg
    assert stored["scenario_seed"] == draw.scenario_seed and stored["seat_percent"] is None
    assert stored["plant.hydraulics.bulk_modulus_pa"] == 1e14
    engine.run([diverges], dataset)
    assert engine.counts == {"ran": 0, "reused": 1, "not_ok": 0}  # failed: final, not repeated


def test_sweep_on_an_existing_scheduler(cluster, tmp_path, capsys) -> None:
    set_file = tmp_path / "two.toml"
    set_file.write_text('name = "two"\nseed = 3\nruns = 2\nduration_s = 1.0\n'
                        'driver_mass_kg = { uniform = [50.0, 120.0] }\n')
    rc = main(["sweep", "--set", str(set_file), "--controllers", "passive,smc_qft",
               "--scheduler", cluster.scheduler_address, "--out", str(tmp_path / "o"), "-q"])
    assert rc == 0
    summary = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert summary["controllers"]["smc_qft"]["runs"] == 2
    assert "smc_qft" in capsys.readouterr().out
    assert len(RunDataset(tmp_path / "o" / "runs")) == 4


def test_sweep_refuses_a_grid_flag_beside_a_set(tmp_path, capsys) -> None:
    assert main(["sweep", "--set", "tuning", "--speeds", "60", "--out", str(tmp_path)]) == 2
    assert "--speeds" in capsys.readouterr().err


# --- tuning --------------------------------------------------------------------------------------
@pytest.mark.parametrize("kind", ["smc_qft", "passive"])
def test_the_tuned_toml_loads_in_seat_controller(engine, tmp_path, kind) -> None:
    tiny = parse_set({**SMALL, "runs": 2})
    holdout = tiny.with_seed(99, runs=2)
    outcome = tune(engine, tmp_path, kind, tiny, holdout, Objective(power_limit_w=5000.0),
                   space_for(kind), trials=2, storage=f"sqlite:///{tmp_path / 'study.db'}",
                   study_name=f"t-{kind}", base_tables={}, dataset=RunDataset(tmp_path / "r"))
    assert outcome.best_toml is not None
    config = load_config(outcome.best_toml)  # seat-controller --config's own loader
    assert config.controller.kind is ControllerKind(kind)
    report = json.loads((tmp_path / "report.json").read_text())
    assert report["trials_complete"] == 2 and report["holdout"]["tuned"]["runs"] == 2
    for name in ("pareto.png", "holdout.png"):
        assert (tmp_path / name).stat().st_size > 5000
    text = outcome.best_toml.read_text()
    if kind == "passive":
        assert "truck.seat_damping_ns_per_m = " in text  # the damper, stated as hardware
    else:
        assert config.controller.gains.lambda_per_s == report["chosen"]["params"][
            "gains.lambda_per_s"]
    # a rerun with the same budget resumes the study: nothing more to run
    again = tune(engine, tmp_path, kind, tiny, holdout, Objective(power_limit_w=5000.0),
                 space_for(kind), trials=2, storage=f"sqlite:///{tmp_path / 'study.db'}",
                 study_name=f"t-{kind}", base_tables={}, dataset=RunDataset(tmp_path / "r"))
    assert json.loads((tmp_path / "report.json").read_text())["trials_run_here"] == 0
    assert again.chosen_trial == outcome.chosen_trial


def test_a_space_file_is_checked_by_name(tmp_path) -> None:
    with pytest.raises(ConfigError, match="gains.lambda"):
        space_for("smc_qft", {"gains.lambda": [1.0, 2.0]})
    with pytest.raises(ConfigError, match="gains.eta_mps2"):
        space_for("smc_qft", {"gains.eta_mps2": [0.5, 0.1]})
    space = space_for("smc_qft", {"reference.follow_hz": 1.0, "estimator.highpass_hz": [0.1, 0.3]})
    names = [p.name for p in space.params]
    assert "reference.follow_hz" not in names and "estimator.highpass_hz" in names
    with pytest.raises(ConfigError, match="pressure_limit_fraction"):
        space_for("smc_qft", {"force_loop.pressure_limit_fraction": [0.5, 1.5]}).check({})


# --- the command and its processes -------------------------------------------------------------
@pytest.mark.parametrize("to_group", [True, False], ids=["ctrl-c-to-group", "sigterm-to-pid"])
def test_an_interrupt_stops_cleanly_and_leaves_no_process(tmp_path, to_group) -> None:
    set_file = tmp_path / "long.toml"
    set_file.write_text('name = "long"\nseed = 1\nruns = 30\nduration_s = 1.0\n')
    out = tmp_path / "o"
    cmd = [sys.executable, "-m", "plant_emulator.sim_cli", "sweep", "--set", str(set_file),
           "--controllers", "smc_qft", "--workers", "2" if to_group else "1", "--out", str(out),
           "-q"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    children: set[psutil.Process] = set()
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and not list((out / "runs").glob("part-*")):
        children |= set(psutil.Process(proc.pid).children(recursive=True))
        time.sleep(0.05)
    assert list((out / "runs").glob("part-*")), "no run finished in time"
    children |= set(psutil.Process(proc.pid).children(recursive=True))
    if to_group:
        os.killpg(proc.pid, signal.SIGINT)  # what a terminal's Ctrl-C does
    else:
        proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert err.strip().splitlines()[-1] == "seat-sim: interrupted"
    assert "Traceback" not in err
    time.sleep(0.5)
    left = [c for c in children if c.is_running() and c.status() != psutil.STATUS_ZOMBIE]
    assert len(children) >= (2 if to_group else 1) and not left  # they existed, and are gone
    kept = len(RunDataset(out / "runs"))
    assert 0 < kept < 30
    if not to_group:
        return  # the resume of a sweep: once is enough
    rerun = subprocess.run(cmd[:-1] + ["-v"], capture_output=True, text=True, timeout=120)
    assert rerun.returncode == 0, rerun.stderr
    assert f"reused {kept} from the dataset" in rerun.stderr
    assert len(RunDataset(out / "runs")) == 30
    again = subprocess.run(cmd[:-1] + ["-v"], capture_output=True, text=True, timeout=120)
    assert again.returncode == 0, again.stderr
    assert "reused 30 from the dataset" in again.stderr
    assert "study engine:" not in again.stderr  # all from the dataset: no cluster started


def test_the_pareto_front_and_the_chosen_trial() -> None:
    from plant_emulator.study.tune import choose, pareto_front

    points = [{"trial": 0, "comfort": 10.0, "power_w": 300.0, "feasible": True},
              {"trial": 1, "comfort": 8.0, "power_w": 400.0, "feasible": True},
              {"trial": 2, "comfort": 9.0, "power_w": 450.0, "feasible": True},  # dominated
              {"trial": 3, "comfort": 5.0, "power_w": 200.0, "feasible": False}]
    front = pareto_front(points)
    assert front == [0, 1]
    assert choose(points, front, two_objective=True, wanted=None) == 1
    assert choose(points, front, two_objective=False, wanted=None) == 1
    assert choose(points, front, two_objective=True, wanted=2) == 2
    assert choose([p | {"feasible": False} for p in points], [], False, None) is None


def test_a_failed_run_or_an_end_stop_makes_a_trial_infeasible() -> None:
    from plant_emulator.study.tune import Objective

    ok = {"status": "ok", "seat_percent": 6.0, "hydraulic_power_mean_w": 300.0,
          "force_peak_n": 900.0, "endstop_hits": 0}
    objective = Objective(aggregate="max", force_limit_n=1000.0, power_limit_w=500.0)
    assert objective.evaluate([ok, ok | {"seat_percent": 8.0}])["feasible"]
    assert objective.evaluate([ok, ok | {"seat_percent": 8.0}])["values"] == [8.0]
    assert not objective.evaluate([ok, ok | {"endstop_hits": 1}])["feasible"]
    assert not objective.evaluate([ok, ok | {"force_peak_n": 1001.0}])["feasible"]
    assert not objective.evaluate([ok, ok | {"hydraulic_power_mean_w": 501.0}])["feasible"]
    failed = {"status": "failed", **dict.fromkeys(METRICS)}
    result = objective.evaluate([ok, failed])
    assert not result["feasible"] and result["not_ok_runs"] == 1
    assert Objective(two_objective=True).evaluate([ok])["values"] == [6.0, 300.0]


def test_a_sweep_takes_each_controllers_tuned_configuration(tmp_path) -> None:
    """`seat-sim sweep --tuned`: best.toml's tables (complete, so they keep their meaning if
    the shipped defaults change) and the passive seat's damper from report.json; a folder
    tuned on the other vehicle is refused."""
    from firmware_py.core.errors import UsageError
    from plant_emulator.study.sweep import sweep_specs, tuned_configurations
    from plant_emulator.study.tune import tuned_toml

    plant = (("seat.damping_ns_per_m", 1234.0),)
    for kind, tables, values in (("passive", {}, plant),
                                 ("smc_qft", {"gains": {"lambda_per_s": 33.0}}, ())):
        (tmp_path / kind).mkdir()
        (tmp_path / kind / "best.toml").write_text(tuned_toml(kind, tables, values, [], "truck"))
        (tmp_path / kind / "report.json").write_text(json.dumps(
            {"set": {"vehicle": "truck"}, "chosen": {"plant_values": [list(v) for v in values]}}))
    tuned = tuned_configurations(tmp_path, ["passive", "smc_qft"], "truck")
    assert tuned["passive"][1] == plant and tuned["smc_qft"][1] == ()
    assert tuned["smc_qft"][0]["gains"]["lambda_per_s"] == 33.0
    assert tuned["smc_qft"][0]["masses"] == {"mass_min_kg": 50.0, "mass_max_kg": 110.0}
    grid = parse_set({"name": "g", "seed": 1, "runs": 1, "vehicle": "truck", "duration_s": 1.0})
    specs = {s.controller: s for s in sweep_specs(grid, ["passive", "smc_qft"],
                                                  per_controller=tuned)}
    assert specs["passive"].plant_values == plant
    assert json.loads(specs["smc_qft"].config_json)["gains"]["lambda_per_s"] == 33.0
    with pytest.raises(UsageError, match="tuned on the truck vehicle"):
        tuned_configurations(tmp_path, ["passive"], "paper")
    with pytest.raises(UsageError, match="skyhook"):
        tuned_configurations(tmp_path, ["skyhook"], "truck")
