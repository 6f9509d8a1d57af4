"""What every command of the project shares: one error path, one set of common options, logging,
and outputs that are checked before the work and written whole or not at all.

    def main(argv=None) -> int:
        return run_command("seat-plant", build_parser, _run, argv, settings=_settings)

* `CommandParser` (an `argparse.ArgumentParser`) reports a bad argument in one line,
  `seat-plant: --speed: invalid float value: 'x' (see --help)`, and exits 2.
* `add_common_options` gives every command `--version`, `--print-config` (the effective
  settings as TOML, then exit 0), `-v/--verbose` and `-q/--quiet` (Python `logging`: INFO by
  default, DEBUG with -v, WARNING with -q, ERROR with -qq).
* `run_command` runs the command: a `SeatError` becomes one line `prog: message` on stderr and
  the error type's exit status (firmware_py.core.errors); Ctrl-C becomes `prog: interrupted`
  and 130; SIGTERM is turned into the same path (`Terminated`) so that `finally` blocks run and
  children are stopped. A bug still shows its traceback: hiding it would hide the bug.
* `prepare_output_dir` and `check_output_file` check the place a command will write before it
  starts work (a `UsageError` naming the option); `write_atomic` writes under a temporary name
  in the same directory and renames, so a reader never sees half a file.
"""

from __future__ import annotations

import argparse
import contextlib
import logging
import os
import signal
import sys
import tempfile
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, NoReturn

from firmware_py import __version__
from firmware_py.core.errors import (
    EXIT_INTERRUPTED,
    EXIT_OK,
    EXIT_USAGE,
    SeatError,
    UsageError,
)

log = logging.getLogger("seat")


class Terminated(BaseException):
    """SIGTERM arrived: unwinds like KeyboardInterrupt, so cleanup runs (`run_command`)."""


class CommandParser(argparse.ArgumentParser):
    """argparse with a one-line error: `prog: message (see --help)`, exit 2."""

    def error(self, message: str) -> NoReturn:
        self.exit(EXIT_USAGE, f"{self.prog}: {message} (see --help)\n")


def add_common_options(parser: argparse.ArgumentParser, *, is_subcommand: bool = False) -> None:
    """--version, --print-config, -v/--verbose, -q/--quiet. On a subcommand's parser
    (`is_subcommand`) the same options without --version, with defaults that do not overwrite
    what was given before the subcommand's name (`seat-sim -v run` and `seat-sim run -v`)."""
    default: Any = argparse.SUPPRESS if is_subcommand else None
    if not is_subcommand:
        parser.add_argument("--version", action="version",
                            version=f"{parser.prog} (active-truck-seat) {__version__}")
    parser.add_argument("--print-config", action="store_true",
                        default=default if is_subcommand else False,
                        help="print the effective settings (TOML) and exit")
    parser.add_argument("-v", "--verbose", action="count", default=default or 0,
                        help="more log output (DEBUG)")
    parser.add_argument("-q", "--quiet", action="count", default=default or 0,
                        help="less log output (-q: warnings, -qq: errors only)")


def setup_logging(prog: str, verbosity: int) -> None:
    """One handler on stderr, `prog: message`; verbosity 0 = INFO, >0 DEBUG, -1 WARNING,
    <= -2 ERROR."""
    level = (logging.DEBUG if verbosity > 0 else logging.INFO if verbosity == 0
             else logging.WARNING if verbosity == -1 else logging.ERROR)
    root = logging.getLogger()
    for handler in list(root.handlers):
        if getattr(handler, "_seat", False):
            root.removeHandler(handler)
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter(f"{prog}: %(message)s"))
    handler._seat = True  # type: ignore[attr-defined]
    root.addHandler(handler)
    # the project's loggers ("seat.*") at the chosen level; other libraries' INFO lines stay
    # out unless -v (pandas, which asammdf imports when python-can loads, logs "NumExpr
    # defaulting to N threads" at INFO on every start)
    root.setLevel(level if verbosity > 0 else max(level, logging.WARNING))
    log.setLevel(level)


def _toml_value(value: object) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    return '"' + str(value).replace("\\", "\\\\").replace('"', '\\"') + '"'


def to_toml(settings: Mapping[str, Any]) -> str:
    """A flat or one-level-nested mapping as TOML (None values are left out: TOML has no null;
    they mean "not set")."""
    lines: list[str] = []
    tables: list[tuple[str, Mapping[str, Any]]] = []
    for key, value in settings.items():
        if isinstance(value, Mapping):
            tables.append((key, value))
        elif value is not None:
            lines.append(f"{key} = {_toml_value(value)}")
    for name, table in tables:
        lines.append(f"\n[{name}]")
        for key, value in table.items():
            if isinstance(value, Mapping):
                lines.append(f"{key} = {{ " + ", ".join(
                    f"{k} = {_toml_value(v)}" for k, v in value.items() if v is not None) + " }")
            elif value is not None:
                lines.append(f"{key} = {_toml_value(value)}")
    return "\n".join(lines).lstrip("\n") + "\n"


def argument_settings(args: argparse.Namespace) -> dict[str, Any]:
    """The parsed arguments as settings (the common options and callables left out)."""
    skip = {"print_config", "verbose", "quiet", "func"}
    return {k: (str(v) if isinstance(v, Path) else v) for k, v in vars(args).items()
            if k not in skip and not callable(v)}


def _raise_terminated(signum: int, frame: object) -> None:
    raise Terminated


def run_command(prog: str, build_parser: Callable[[], argparse.ArgumentParser],
                run: Callable[[argparse.Namespace], int], argv: list[str] | None = None, *,
                settings: Callable[[argparse.Namespace], Mapping[str, Any]] | None = None,
                handle_sigterm: bool = True) -> int:
    """Parse, then run `run(args)` on the one error path (module docstring); returns the exit
    status. `settings(args)` gives what --print-config prints (default: the arguments).
    `handle_sigterm=False` for a command that installs its own SIGTERM handler (the loops,
    which end their cycle and write their outputs)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    setup_logging(prog, getattr(args, "verbose", 0) - getattr(args, "quiet", 0))
    try:
        if getattr(args, "print_config", False):
            print(to_toml(settings(args) if settings is not None else argument_settings(args)),
                  end="")
            return EXIT_OK
        if handle_sigterm and threading_is_main():
            signal.signal(signal.SIGTERM, _raise_terminated)
        return run(args)
    except SeatError as err:
        log.error("%s", err)
        return err.exit_code
    except (KeyboardInterrupt, Terminated):
        log.error("interrupted")
        return EXIT_INTERRUPTED
    except BrokenPipeError:
        # the reader of our stdout went away (`seat-sim ... | head`): not an error of ours
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return EXIT_OK


def threading_is_main() -> bool:
    import threading

    return threading.current_thread() is threading.main_thread()


# --- outputs -----------------------------------------------------------------------------------
def prepare_output_dir(path: Path, option: str) -> Path:
    """Create `path` (and parents) and prove it writable before any work starts.

    Raises:
        UsageError: it cannot be created or written (names `option`, the path and why).
    """
    try:
        path.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=".write-test-", dir=path)
        os.close(fd)
        os.unlink(probe)
    except OSError as err:
        raise UsageError(f"{option} {path}: cannot write there ({err.strerror or err})") from err
    return path


def check_output_file(path: Path, option: str) -> Path:
    """The directory of output file `path` exists or can be made, and is writable.

    Raises:
        UsageError: it cannot be (names `option`).
    """
    if path.is_dir():
        raise UsageError(f"{option} {path}: is a directory, expected a file name")
    prepare_output_dir(path.parent if str(path.parent) else Path("."), option)
    return path


def write_atomic(path: Path, data: str | bytes) -> None:
    """Write `data` to `path` whole or not at all: a temporary file in the same directory,
    flushed and fsync'ed, then renamed over `path`.

    Raises:
        UsageError: the directory is not writable (checked before, this is the rare race).
    """
    path = Path(path)
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
        try:
            with os.fdopen(fd, "wb") as fh:
                fh.write(data.encode() if isinstance(data, str) else data)
                fh.flush()
                os.fsync(fh.fileno())
            os.replace(tmp, path)
        except BaseException:
            with contextlib.suppress(OSError):
                os.unlink(tmp)
            raise
    except OSError as err:
        raise UsageError(f"{path}: cannot write ({err.strerror or err})") from err


def atomic_path(path: Path) -> Path:
    """A temporary name beside `path` for writers that need a file name (numpy's savez):
    write there, then `os.replace(tmp, path)`."""
    return path.with_name(f".{path.name}.{os.getpid()}.tmp{path.suffix}")
