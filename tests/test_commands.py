"""Every command of [project.scripts] on its one error path (issue 13, item 3).

A table of bad inputs per command and subcommand (a bad flag value, a missing file, an output
under a place that cannot be written, a bad config field, a config field of the wrong type):
each must give exactly one line on stderr naming the problem, a non-zero exit, no traceback and
nothing written. Then every command's --version and --print-config, and -v/-q.

The commands run in this process (`main(argv)`, as tests/test_deploy.py does): a row costs
milliseconds instead of the 1-3 s of importing numpy, numba and python-can afresh, and a bug
that would be a traceback surfaces as the exception itself. A SIGALRM bounds every row, so a
check that is missing (a bad value that starts the work) fails the row instead of hanging.
"""

from __future__ import annotations

import contextlib
import importlib
import logging
import signal
import subprocess
import sys
import tomllib
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

#: command -> the module whose main() it runs (checked against pyproject.toml below)
COMMANDS = {
    "seat-controller": "firmware_py.runtime.cli",
    "seat-plant": "plant_emulator.plant_process",
    "seat-hil": "plant_emulator.hil",
    "seat-bench": "plant_emulator.jitter",
    "seat-sim": "plant_emulator.sim_cli",
    "seat-log": "firmware_py.fieldlog.cli",
    "seat-install": "firmware_py.deploy",
}
#: commands with subcommands: every subcommand must have rows in the table
SUBCOMMANDS = {"seat-bench": {"jitter"}, "seat-sim": {"paper", "run", "sweep", "tune"},
               "seat-log": {"record", "summarize", "export"}}

ROW_TIMEOUT_S = 60


@dataclass(frozen=True)
class Bad:
    """One bad input: `argv` (with {tmp}, {blocked}, {cfg} filled in), `names`: what the one
    line must contain, `cfg`: the text of {cfg} when the row needs a config file."""

    command: str
    argv: tuple[str, ...]
    names: str
    cfg: str | None = None
    cfg_name: str = "bad.toml"

    @property
    def id(self) -> str:
        return f"{self.command} {' '.join(self.argv)}".replace("{", "").replace("}", "")


# A path under a regular file: cannot be created, not even as root (ENOTDIR).
BLOCKED = "{blocked}/out"
SET_BAD_FIELD = 'name = "x"\nseed = 1\nruns = 2\nduration_s = 1.0\nno_such_field = 3\n'
SET_WRONG_TYPE = 'name = "x"\nseed = 1\nruns = "two"\nduration_s = 1.0\n'

TABLE = [
    # seat-controller
    Bad("seat-controller", ("--priority", "high"), "--priority"),
    Bad("seat-controller", ("--duration", "-1"), "--duration"),
    Bad("seat-controller", ("--config", "{tmp}/missing.toml"), "missing.toml"),
    Bad("seat-controller", ("--bus", "virtual:x", "--duration", "1", "--stats-out",
                            BLOCKED + "/s.json"), "--stats-out"),
    Bad("seat-controller", ("--bus", "virtual:x", "--duration", "1", "--cycles-out",
                            BLOCKED + "/c.npz"), "--cycles-out"),
    Bad("seat-controller", ("--config", "{cfg}", "--bus", "virtual:x"), "no_such_field",
        cfg="[loop]\nno_such_field = 1\n"),
    Bad("seat-controller", ("--config", "{cfg}", "--bus", "virtual:x"), "lock_memory",
        cfg='[loop]\nlock_memory = "yes"\n'),
    Bad("seat-controller", ("--config", "{cfg}", "--bus", "virtual:x"), "watchdog",
        cfg='[loop]\nwatchdog = "no"\n'),
    Bad("seat-controller", ("--config", "{cfg}", "--bus", "virtual:x"), "bad.toml",
        cfg="[loop\n"),
    Bad("seat-controller", ("--bus", ""), "bus: must be a bus spec"),
    # seat-plant
    Bad("seat-plant", ("--speed", "fast"), "--speed"),
    Bad("seat-plant", ("--bus", "virtual:x", "--out", BLOCKED), "--out"),
    Bad("seat-plant", ("--bus", "virtual:x", "--out", "{tmp}/o", "--duration", "-1"),
        "duration"),
    Bad("seat-plant", ("--bus", "virtual:x", "--out", "{tmp}/o", "--drop-rate", "2"),
        "drop"),
    Bad("seat-plant", ("--bus", "virtual:x", "--out", "{tmp}/o", "--road-class", "Z"),
        "road_class"),
    # seat-hil
    Bad("seat-hil", ("--out", BLOCKED, "--mode", "lockstep"), "--out"),
    Bad("seat-hil", ("--out", "{tmp}/o", "--speed", "fast"), "--speed"),
    Bad("seat-hil", ("--out", "{tmp}/o", "--duration", "-1"), "duration"),
    Bad("seat-hil", ("--out", "{tmp}/o", "--candump", BLOCKED + "/x.log"), "--candump"),
    Bad("seat-hil", ("--out", "{tmp}/o", "--bus", ""), "--bus"),
    Bad("seat-hil", ("--out", "{tmp}/o", "--controller", "passive"), "passive"),
    # seat-bench jitter
    Bad("seat-bench", ("jitter", "--out", "{tmp}/o", "--duration", "-1"), "--duration"),
    Bad("seat-bench", ("jitter", "--out", BLOCKED, "--duration", "1"), "--out"),
    Bad("seat-bench", ("jitter", "--out", "{tmp}/o", "--priority", "100"), "priority"),
    Bad("seat-bench", ("jitter", "--out", "{tmp}/o", "--cpu", "one"), "--cpu"),
    # seat-sim paper / run / sweep / tune
    Bad("seat-sim", ("paper", "--out", BLOCKED), "--out"),
    Bad("seat-sim", ("paper", "--out", "{tmp}/o", "--duration", "1"), "duration"),
    Bad("seat-sim", ("paper", "--out", "{tmp}/o", "--mass", "heavy"), "--mass"),
    Bad("seat-sim", ("run", "--out", BLOCKED, "--duration", "1"), "--out"),
    Bad("seat-sim", ("run", "--out", "{tmp}/o", "--duration", "-1"), "duration"),
    Bad("seat-sim", ("run", "--out", "{tmp}/o", "--road-class", "Z"), "road_class"),
    Bad("seat-sim", ("sweep", "--out", BLOCKED, "--duration", "1"), "--out"),
    Bad("seat-sim", ("sweep", "--out", "{tmp}/o", "--set", "{tmp}/missing.toml"),
        "missing.toml"),
    Bad("seat-sim", ("sweep", "--out", "{tmp}/o", "--set", "{cfg}"), "no_such_field",
        cfg=SET_BAD_FIELD),
    Bad("seat-sim", ("sweep", "--out", "{tmp}/o", "--set", "{cfg}"), "runs",
        cfg=SET_WRONG_TYPE),
    Bad("seat-sim", ("sweep", "--out", "{tmp}/o", "--duration", "1", "--config", "{cfg}"),
        "lock_memory", cfg='[loop]\nlock_memory = "yes"\n'),
    Bad("seat-sim", ("sweep", "--out", "{tmp}/o", "--duration", "1", "--workers", "0"),
        "--workers"),
    Bad("seat-sim", ("tune", "--out", BLOCKED, "--set", "tuning"), "--out"),
    Bad("seat-sim", ("tune", "--out", "{tmp}/o", "--set", "{tmp}/missing.toml"),
        "missing.toml"),
    Bad("seat-sim", ("tune", "--out", "{tmp}/o", "--set", "tuning", "--trials", "0"),
        "--trials"),
    Bad("seat-sim", ("tune", "--out", "{tmp}/o", "--set", "tuning", "--space",
                     "{tmp}/missing.toml"), "missing.toml"),
    # seat-log record / summarize / export
    Bad("seat-log", ("record", "--bus", "virtual:x", "--dir", "{tmp}/o", "--rotate-mb", "-5"),
        "--rotate-mb"),
    Bad("seat-log", ("record", "--bus", "virtual:x", "--dir", BLOCKED), "--dir"),
    Bad("seat-log", ("record", "--bus", "virtual:x", "--dir", "{tmp}/o", "--format", "csv"),
        "--format"),
    Bad("seat-log", ("record", "--config", "{cfg}"), "log_dir",
        cfg='bus = "virtual:x"\nlog_dir = 5\n'),
    Bad("seat-log", ("record", "--config", "{cfg}", "--dir", "{tmp}/o"), "lock_memory",
        cfg='bus = "virtual:x"\n[loop]\nlock_memory = "yes"\n'),
    Bad("seat-log", ("record", "--config", "{tmp}/missing.toml"), "missing.toml"),
    Bad("seat-log", ("summarize", "{tmp}/missing.log", "--out", "{tmp}/o"), "missing.log"),
    Bad("seat-log", ("summarize", "/etc/passwd", "--out", "{tmp}/o"), "/etc/passwd"),
    Bad("seat-log", ("summarize", "{cfg}", "--out", BLOCKED), "--out",
        cfg="(0.000000) can0 123#00 R\n", cfg_name="one.log"),
    Bad("seat-log", ("export", "{tmp}/missing.log", "--out", "{tmp}/o.mf4"), "missing.log"),
    Bad("seat-log", ("export", "{cfg}", "--out", BLOCKED + "/x.mf4"), "--out",
        cfg="(0.000000) can0 123#00 R\n", cfg_name="one.log"),
    # seat-install
    Bad("seat-install", ("--root", BLOCKED, "--bindir", "/usr/local/bin"), "--root"),
    Bad("seat-install", ("--root", "{tmp}", "--bindir", "bin"), "--bindir"),
]


def _main(command: str) -> Callable[[list[str]], int]:
    return importlib.import_module(COMMANDS[command]).main


def _fill(arg: str, tmp: Path, cfg: Path | None) -> str:
    return arg.format(tmp=tmp, blocked=tmp / "blocker", cfg=cfg)


def _files(root: Path) -> set[Path]:
    return {p for p in root.rglob("*")}


@contextlib.contextmanager
def _bounded(seconds: int) -> Iterator[None]:
    def expire(signum: int, frame: object) -> None:
        raise TimeoutError(f"still running after {seconds} s: the bad input started the work")

    previous = signal.signal(signal.SIGALRM, expire)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)


@pytest.fixture
def run(capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch,
        tmp_path: Path) -> Iterator[Callable[[str, list[str]], tuple[int, str, str]]]:
    """`run(command, argv)` -> (exit status, stdout, stderr), in tmp_path, handlers restored."""
    monkeypatch.chdir(tmp_path)
    root_logger = logging.getLogger()
    level = root_logger.level
    handlers = {s: signal.getsignal(s) for s in (signal.SIGTERM, signal.SIGINT)}

    def go(command: str, argv: list[str]) -> tuple[int, str, str]:
        capsys.readouterr()
        with _bounded(ROW_TIMEOUT_S):
            try:
                rc = _main(command)(argv)
            except SystemExit as exit_:  # argparse (--version, --help, its one-line error)
                rc = exit_.code if isinstance(exit_.code, int) else 1
        out, err = capsys.readouterr()
        return rc, out, err

    yield go
    for handler in [h for h in root_logger.handlers if getattr(h, "_seat", False)]:
        root_logger.removeHandler(handler)
    root_logger.setLevel(level)
    for s, h in handlers.items():
        signal.signal(s, h)


def test_the_table_covers_every_command_and_subcommand() -> None:
    """A command added to pyproject.toml, or a subcommand to a parser, without rows here fails."""
    scripts = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["scripts"]
    assert {k: v.partition(":")[0] for k, v in scripts.items()} == COMMANDS
    assert {row.command for row in TABLE} == set(COMMANDS)
    for command, expected in SUBCOMMANDS.items():
        parser = importlib.import_module(COMMANDS[command]).build_parser()
        choices = next(a.choices for a in parser._actions if a.choices and a.dest == "command")
        assert set(choices) == expected, command
        assert {row.argv[0] for row in TABLE if row.command == command} == expected


@pytest.mark.parametrize("row", TABLE, ids=[row.id for row in TABLE])
def test_a_bad_input_is_one_line_a_failure_and_nothing_written(row: Bad, run, tmp_path) -> None:
    (tmp_path / "blocker").write_text("a file, so nothing can be created under it\n")
    cfg = None
    if row.cfg is not None:
        cfg = tmp_path / row.cfg_name
        cfg.write_text(row.cfg)
    before = _files(tmp_path)
    rc, out, err = run(row.command, [_fill(a, tmp_path, cfg) for a in row.argv])
    lines = err.strip().splitlines()
    assert rc != 0, f"exit 0 on a bad input; stderr: {err!r}"
    assert "Traceback" not in err
    assert len(lines) == 1, f"not one line: {err!r}"
    assert lines[0].startswith(f"{row.command}") and row.names in lines[0], lines[0]
    assert _files(tmp_path) - before == set(), f"written: {sorted(_files(tmp_path) - before)}"


@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_version(command: str, run) -> None:
    rc, out, err = run(command, ["--version"])
    from firmware_py import __version__

    assert rc == 0 and out.strip() == f"{command} (active-truck-seat) {__version__}", (out, err)


#: the least each command needs to reach --print-config, and a setting the output must show
PRINT_CONFIG = [
    ("seat-controller", ["--bus", "virtual:pc", "--duration", "3"], "virtual:pc"),
    ("seat-plant", ["--bus", "virtual:pc", "--out", "o", "--speed", "70"], "speed"),
    ("seat-hil", ["--out", "o", "--speed", "70"], "speed"),
    ("seat-bench", ["jitter", "--out", "o", "--duration", "3"], "duration"),
    ("seat-sim", ["paper", "--out", "o", "--mass", "80"], "mass"),
    ("seat-sim", ["run", "--out", "o", "--speed", "70"], "speed"),
    ("seat-sim", ["sweep", "--out", "o", "--duration", "3"], "duration"),
    ("seat-sim", ["tune", "--out", "o", "--set", "tuning", "--trials", "3"], "trials"),
    ("seat-log", ["record", "--bus", "virtual:pc", "--dir", "d"], "virtual:pc"),
    ("seat-log", ["summarize", "x.log", "--out", "o"], "x.log"),
    ("seat-log", ["export", "x.log", "--out", "o.mf4"], "o.mf4"),
    ("seat-install", ["--root", "r", "--bindir", "/usr/local/bin"], "/usr/local/bin"),
]


@pytest.mark.parametrize("command,argv,shows", PRINT_CONFIG,
                         ids=[" ".join([c, *a[:1]]) for c, a, _ in PRINT_CONFIG])
def test_print_config_is_toml_of_the_settings_and_writes_nothing(command, argv, shows, run,
                                                                 tmp_path) -> None:
    before = _files(tmp_path)
    rc, out, err = run(command, [*argv, "--print-config"])
    assert rc == 0, err
    assert shows in out
    tomllib.loads(out)  # it is TOML
    assert _files(tmp_path) == before


def test_every_command_has_print_config() -> None:
    assert {c for c, _, _ in PRINT_CONFIG} == set(COMMANDS)
    for command, subs in SUBCOMMANDS.items():
        assert {a[0] for c, a, _ in PRINT_CONFIG if c == command} == subs


@pytest.mark.parametrize("command,argv", [(c, a) for c, a, _ in PRINT_CONFIG],
                         ids=[" ".join([c, *a[:1]]) for c, a, _ in PRINT_CONFIG])
def test_verbose_and_quiet_set_the_log_level(command, argv, run) -> None:
    """-v is DEBUG, -q WARNING, -qq ERROR, none INFO: on the project's logger, every command."""
    seat = logging.getLogger("seat")
    for flags, level in (([], logging.INFO), (["-v"], logging.DEBUG),
                         (["-q"], logging.WARNING), (["-qq"], logging.ERROR)):
        rc, _, err = run(command, [*argv, *flags, "--print-config"])
        assert rc == 0, err
        assert seat.level == level, (flags, logging.getLevelName(seat.level))


def test_quiet_silences_info(run) -> None:
    """What -q changes on stderr, on a command that logs as it works (seat-controller's start
    and stop lines), and that -v keeps them."""
    common = ["--bus", "virtual:quiet", "--duration", "0.2", "--no-lock-memory"]
    rc, _, normal = run("seat-controller", common)
    assert rc == 0 and "stopped after" in normal, normal
    rc, _, quiet = run("seat-controller", [*common, "-q"])
    assert rc == 0 and quiet == "", quiet
    rc, _, verbose = run("seat-controller", [*common, "-v"])
    assert rc == 0 and "stopped after" in verbose, verbose


if sys.platform != "linux":  # pragma: no cover
    pytestmark = pytest.mark.skip(reason="the commands are Linux programs")


PLANT_COMMANDS = [c for c, m in COMMANDS.items() if m.startswith("plant_emulator.")]


@pytest.mark.parametrize("command", PLANT_COMMANDS)
def test_a_plant_command_without_numba_names_the_extra(command: str) -> None:
    """After a plain `pip install .` (no bench extra) the plant's commands say which extra
    they need, in one line, instead of a ModuleNotFoundError traceback: numba is hidden from
    a fresh interpreter (sys.modules["numba"] = None makes it unimportable)."""
    code = (f"import sys; sys.modules['numba'] = None; sys.argv = [{command!r}, '--help']; "
            f"from {COMMANDS[command]} import main; sys.exit(main())")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=ROW_TIMEOUT_S, cwd=ROOT)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.splitlines() == [
        f"{command}: the plant model needs numba: pip install 'active-truck-seat[bench]'"
    ], proc.stderr
    assert proc.stdout == ""
