"""The project's one error family, and the validators that raise it.

Every error the project raises on purpose is a `SeatError`; each kind also subclasses the
builtin that says what it means (python-control's `ControlArgument(TypeError)` is the model),
so a caller can catch it either way. Each kind carries the exit status a command gives for it,
so the commands pick their status by the error's type, never by its text:

    error (builtin)                   meaning                                            exit
    ConfigError (ValueError)          a parameter, config field or input file is wrong      2
    UsageError (ValueError)           a command-line argument or output location is wrong   2
    CanLinkError (OSError)            a CAN bus could not be opened or used                 3
    UnavailableError (RuntimeError)   a tool, privilege or bus this command needs is absent 3
    FrameEncodeError (ValueError)     a frame would not encode: a caller's bug              1
    PlantDivergedError (ArithmeticError)  the plant's state became non-finite             1
    HilError (RuntimeError)           a process of a HIL run or benchmark failed            1

A bug in a caller (a wrong type handed to a function) is a plain `TypeError` or `ValueError`,
not a `SeatError`: it is not a condition the user can mend. Ctrl-C is not an error: every
command ends on it with one line and status 130 (`EXIT_INTERRUPTED`).
"""

from __future__ import annotations

EXIT_OK = 0
EXIT_FAILURE = 1
EXIT_USAGE = 2
EXIT_UNAVAILABLE = 3
EXIT_INTERRUPTED = 130  # 128 + SIGINT, as a shell reports a command stopped by Ctrl-C


class SeatError(Exception):
    """Base of every error this project raises on purpose."""

    exit_code = EXIT_FAILURE


class ConfigError(SeatError, ValueError):
    """A parameter or configuration value is out of its domain; the message names the field."""

    exit_code = EXIT_USAGE


class UsageError(SeatError, ValueError):
    """A command-line argument, or the place a command is asked to write, is wrong."""

    exit_code = EXIT_USAGE


class CanLinkError(SeatError, OSError):
    """The CAN bus could not be opened or used; the message says what to do."""

    exit_code = EXIT_UNAVAILABLE


class UnavailableError(SeatError, RuntimeError):
    """Something the command needs cannot be had on this machine (the message says what)."""

    exit_code = EXIT_UNAVAILABLE


class FrameEncodeError(SeatError, ValueError):
    """A frame could not be encoded; the message names message, signal, limit and value."""


class PlantDivergedError(SeatError, ArithmeticError):
    """The plant's state became non-finite: its internal step is too coarse for its parameters."""


class HilError(SeatError, RuntimeError):
    """A process of a HIL run or a benchmark failed; the message carries its output's tail."""


def require(condition: bool, field: str, rule: str, value: object) -> None:
    """Raise `ConfigError` naming `field`, the violated `rule` and the offending `value`."""
    if not condition:
        raise ConfigError(f"{field}: must be {rule}, got {value!r}")


def require_finite_positive(field: str, value: float) -> None:
    """`value` must be a finite number > 0."""
    require(is_finite_number(value) and value > 0.0, field, "a finite number > 0", value)


def require_finite(field: str, value: float) -> None:
    """`value` must be a finite number."""
    require(is_finite_number(value), field, "a finite number", value)


def require_bool(field: str, value: object) -> None:
    """`value` must be True or False (not 0/1, not a string: a TOML "no" is not false)."""
    require(isinstance(value, bool), field, "true or false", value)


def require_int(field: str, value: object, minimum: int | None = None,
                maximum: int | None = None) -> None:
    """`value` must be an integer (not a bool) within [minimum, maximum] where given."""
    ok = isinstance(value, int) and not isinstance(value, bool)
    if ok and minimum is not None:
        ok = value >= minimum  # type: ignore[operator]
    if ok and maximum is not None:
        ok = value <= maximum  # type: ignore[operator]
    rule = "an integer" + (f" >= {minimum}" if minimum is not None and maximum is None else "") \
        + (f" in {minimum}..{maximum}" if minimum is not None and maximum is not None else "") \
        + (f" <= {maximum}" if minimum is None and maximum is not None else "")
    require(ok, field, rule, value)


def is_finite_number(value: object) -> bool:
    """True for an int or float (not a bool) that is neither NaN nor infinite."""
    return isinstance(value, (int, float)) and not isinstance(value, bool) and (
        value == value and value not in (float("inf"), float("-inf"))
    )
