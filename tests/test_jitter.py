"""seat-bench jitter: the statistics, the cyclictest parsing and the CLI (no timing runs)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from firmware_py.core.errors import HilError
from plant_emulator import jitter
from plant_emulator.harness import Start, netns_unavailable_reason

CYCLICTEST_HIST = """\
# /dev/cpu_dma_latency set to 0us
# Histogram
000000 000000
000001 000002
000002 000005
000003 000002
000004 000000
000005 000001
# Total: 000000012
# Min Latencies: 00001
# Avg Latencies: 00002
# Max Latencies: 03610
# Histogram Overflows: 00002
# Histogram Overflow at cycle number:
# Thread 0: 02445 02529
"""


def test_cyclictest_histogram_is_parsed_with_its_overflows() -> None:
    r = jitter.parse_cyclictest_histogram(CYCLICTEST_HIST)
    assert r.counts.tolist() == [0, 2, 5, 2, 0, 1]
    assert r.overflows == 2
    assert r.total == 12
    assert (r.min_us, r.avg_us, r.max_us) == (1.0, 2.0, 3610.0)


def test_text_without_histogram_is_refused() -> None:
    with pytest.raises(HilError, match="no histogram"):
        jitter.parse_cyclictest_histogram("# Total: 0\n")


def test_histogram_percentiles_take_the_bin_and_put_overflows_at_the_max() -> None:
    counts = np.array([0, 2, 5, 2, 0, 1])
    q = jitter.histogram_percentiles(counts, overflows=2, max_us=3610.0)
    # 12 samples: rank 6 (p50) is in bin 2, rank 11 (p90) is the first overflow
    assert q["p50"] == 2.0
    assert q["p90"] == 3610.0
    assert jitter.histogram_percentiles(counts, 0, 5.0)["p90"] == 3.0  # rank 9 of 10: bin 3
    assert q["max"] == 3610.0
    assert q["n"] == 12


def test_histogram_percentiles_match_numpy_on_integer_samples() -> None:
    rng = np.random.default_rng(3)
    samples = rng.integers(0, 300, size=10_000)
    counts = np.bincount(samples, minlength=400)
    q = jitter.histogram_percentiles(counts, 0, float(samples.max()))
    srt = np.sort(samples)
    for key, p in (("p50", 50), ("p90", 90), ("p99", 99), ("p99_9", 99.9)):
        assert q[key] == srt[int(np.ceil(p / 100 * samples.size)) - 1]


def test_rate_at_least_counts_the_bins_from_the_limit_and_the_overflows() -> None:
    counts = np.zeros(2000, dtype=np.int64)
    counts[10] = 990
    counts[999] = 3
    counts[1000] = 4
    counts[1500] = 1
    n, rate = jitter.rate_at_least(counts, overflows=2, limit_us=1000)
    assert n == 7
    assert rate == pytest.approx(7 / 1000)
    assert jitter.rate_at_least(counts[:500], 2, 1000) == (2, pytest.approx(2 / 992))


def test_a_miss_is_a_command_sent_after_the_period_ended() -> None:
    period = 1_000_000
    deadline = np.array([0, 1, 2, 3]) * period
    sent = deadline + np.array([200_000, period, period + 1, 3 * period])
    assert jitter.missed_deadlines(deadline, sent, period).tolist() == [False, False, True, True]


def test_percentiles_and_ratios() -> None:
    a = np.arange(1, 1001, dtype=float)
    q = jitter.percentiles(a)
    assert q["p50"] == pytest.approx(500.5)
    assert q["max"] == 1000.0
    assert jitter.percentiles(np.array([])) == {}
    r = jitter.ratios({"p50": 10.0, "p99": 40.0, "max": 5.0}, {"p50": 5.0, "p99": 0.0, "max": 5.0})
    assert r == {"p50": 2.0, "p99": None, "max": 1.0}


def test_targets_judge_each_figure_against_its_limit() -> None:
    ours = {"compute_us": {"p99": 120.0}, "wakeup_latency_us": {"p99": 90.0},
            "miss_rate": 0.003, "cpu_use_at_1khz": 0.3}
    floor = {"wakeup_latency_us": {"p99": 50.0}, "rate_at_least_1ms": 0.001, "cycles": 10_000}
    t = jitter.targets(ours, floor)
    assert t["compute_p99"]["met"] is False and t["compute_p99"]["limit_us"] == 50.0
    assert t["cpu_use_at_1khz"]["met"] is False
    assert t["wakeup_p99_le_2x_cyclictest"] == {"value_us": 90.0, "limit_us": 100.0, "met": True}
    assert t["miss_rate_le_2x_cyclictest_1ms_rate"]["met"] is False
    # a floor with no latency over 1 ms is judged at its resolution: one cycle in its count
    t0 = jitter.targets({**ours, "miss_rate": 0.0001}, {**floor, "rate_at_least_1ms": 0.0})
    assert t0["miss_rate_le_2x_cyclictest_1ms_rate"]["limit"] == pytest.approx(2e-4)
    assert t0["miss_rate_le_2x_cyclictest_1ms_rate"]["met"] is True


def test_references_judge_compute_latency_and_late_commands() -> None:
    """The lean cycle widens the compute limit on a noisy machine; sensor-to-command is judged
    against the transport floor; late commands against cyclictest's rate past the window."""
    ours = {"compute_us": {"p50": 30.0, "p99": 60.0}, "wakeup_latency_us": {"p99": 90.0},
            "miss_rate": 0.0, "cpu_use_at_1khz": 0.04,
            "sensor_to_command_us": {"p50": 150.0, "p99": 400.0}, "plant_late_rate": 0.002,
            "cycles": 1000, "missed_deadlines": 0, "plant_steps": 1000,
            "plant_commands_late_or_lost": 2}
    floor = {"wakeup_latency_us": {"p99": 50.0}, "rate_at_least_1ms": 0.0, "cycles": 10_000,
             "rate_later_than_window": 0.0015, "latencies_at_least_1ms": 0}
    r = {"controller": ours, "cyclictest": floor, "ratios": {}}
    jitter.add_references(r, {"latency_us": {"p50": 100.0, "p99": 200.0}},
                          {"p50": 12.0, "p99": 45.0, "p99_9": 80.0, "n": 20000},
                          {"compute_us": {"p50": 300.0, "p99": 600.0}})
    t = r["targets"]
    assert t["compute_p99"]["limit_us"] == pytest.approx(67.5) and t["compute_p99"]["met"]
    assert t["cpu_use_at_1khz"]["met"] is True
    assert t["sensor_to_command_p50_le_1.5x_transport_floor"]["met"] is True
    assert t["sensor_to_command_p99_le_1.5x_transport_floor"]["met"] is False
    assert t["commands_after_window"]["limit"] == pytest.approx(0.003)
    assert t["commands_after_window"]["met"] is True
    assert r["ratios"]["python_can_compute_over_lean"] == {"p50": 10.0, "p99": 10.0}
    assert r["ratios"]["sensor_to_command_over_transport_floor"]["p99"] == 2.0
    text = jitter.format_summary({**r, "not_set": []})
    assert "transport floor" in text and "python-can / lean compute" in text


def test_cyclictest_command_uses_our_period_priority_and_cpu(tmp_path: Path) -> None:
    cmd = jitter.cyclictest_command(20.0, 80, 1, tmp_path / "h")
    assert cmd[0] == "cyclictest"
    for a, b in (("-i", "1000"), ("-l", "20000"), ("-p", "80"), ("-a", "1")):
        assert cmd[cmd.index(a) + 1] == b
    assert "-m" in cmd
    assert "-p" not in jitter.cyclictest_command(1.0, None, None, tmp_path / "h")


def test_hil_plan_runs_both_processes_with_the_settings(tmp_path: Path) -> None:
    o = jitter.JitterOptions(duration_s=5, out=tmp_path, spin_us=30, align_us=40)
    plan = jitter.hil_plan(o, tmp_path)
    starts = {s.name: s for s in plan if isinstance(s, Start)}
    assert [s.kind for s in starts.values()] == ["controller", "plant"]
    ctl, plant = " ".join(starts["controller"].args), " ".join(starts["plant"].args)
    for piece in ("--wake deadline", "--align-us 40", "--spin-us 30", "--priority 80",
                  "--cpu 1", "--cycles-out"):
        assert piece in ctl
    for piece in ("--priority 79", "--cpu 0", "--duration 5"):
        assert piece in plant
    # the plant starts only once the controller's bus is open, and both are waited for
    kinds = [type(s).__name__ for s in plan]
    assert kinds == ["Start", "WaitLine", "Start", "Wait", "Wait"]


def test_help_names_the_options(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        jitter.main(["jitter", "--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    for opt in ("--duration", "--out", "--priority", "--cpu", "--bus", "--plant-priority"):
        assert opt in out


def test_without_privileges_the_probe_says_what_it_cannot_set(
        monkeypatch: pytest.MonkeyPatch) -> None:
    def refuse(*args: object) -> None:
        raise PermissionError(1, "Operation not permitted")

    monkeypatch.setattr(jitter.os, "geteuid", lambda: 1000)
    monkeypatch.setattr(jitter.os, "sched_setscheduler", refuse)
    import resource

    monkeypatch.setattr(resource, "getrlimit", lambda which: (8 << 20, 8 << 20))
    p = jitter.probe_privileges(80)
    assert not p.is_root and not p.can_fifo and not p.can_lock
    text = " ".join(p.notes)
    assert "SCHED_FIFO 80" in text and "cyclictest cannot run" in text
    assert "mlockall" in text


def test_a_run_without_privileges_reports_them_and_still_summarises(
        monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    """The not-root path end to end, with the processes replaced by their output files."""
    monkeypatch.setattr(jitter, "probe_privileges", lambda prio: jitter.Privileges(
        False, False, False, ["SCHED_FIFO 80: not permitted"]))
    monkeypatch.setattr(jitter, "run_cyclictest",
                        lambda o, out: (None, "cyclictest could not run: no permission"))
    seen: dict[str, object] = {}

    def fake_hil(o: jitter.JitterOptions, out: Path) -> None:
        seen.update(priority=o.priority, plant_priority=o.plant_priority)
        period = 1_000_000
        deadline = np.arange(100, dtype=np.int64) * period
        sent = deadline + 300_000
        sent[7] = deadline[7] + 2 * period
        np.savez(out / "cycles.npz", deadline_ns=deadline, wakeup_ns=np.full(100, 20_000),
                 compute_ns=np.full(100, 280_000), sent_ns=sent)
        (out / "controller.json").write_text(json.dumps(
            {"overruns": 1, "process": {"cpu_fraction": 0.3}, "final_mode": "ACTIVE"}))
        (out / "controller.log").write_text("real-time: applied: affinity cpu 1 | not applied: "
                                            "mlockall: no (needs CAP_IPC_LOCK)\n")

    monkeypatch.setattr(jitter, "run_hil", fake_hil)
    r = jitter.run_jitter(jitter.JitterOptions(
        duration_s=0.1, out=tmp_path, transport_floor=False, lean_cycle=None,
        compare_python_can=False))
    assert seen == {"priority": None, "plant_priority": None}
    assert r["controller"]["missed_deadlines"] == 1
    assert r["controller"]["miss_rate"] == pytest.approx(0.01)
    assert r["cyclictest"] == {} and r["ratios"] == {}
    assert "lean reference cycle: skipped (--no-lean-cycle)" in r["not_set"]
    assert any("cyclictest could not run" in n for n in r["not_set"])
    assert any(n.startswith("seat-controller: mlockall") for n in r["not_set"])
    assert json.loads((tmp_path / "jitter.json").read_text())["not_set"] == r["not_set"]
    assert "not set:" in jitter.format_summary(r)


@pytest.mark.skipif(netns_unavailable_reason() is not None,
                    reason=str(netns_unavailable_reason()))
def test_transport_floor_ping_pong_runs_over_the_bus(tmp_path: Path) -> None:
    """The bare ping-pong as seat-bench runs it: two processes, a private namespace, every
    ping answered and timed (the figures themselves are not judged: they are the machine's)."""
    o = jitter.JitterOptions(duration_s=0.5, out=tmp_path, priority=None, cpu=None,
                             plant_priority=None, plant_cpu=None)
    r = jitter.run_transport_floor(o, tmp_path)
    assert "error" not in r, r
    assert r["steps"] == 500
    assert r["answered_in_window"] + r["late_or_lost"] == 500
    assert r["answered_in_window"] > 0
    assert 0 < r["latency_us"]["p50"] <= r["latency_us"]["p99"] <= r["window_us"] + 1000
