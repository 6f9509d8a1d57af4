"""One exception family for the firmware package."""

from __future__ import annotations


class SeatError(Exception):
    """Base of every error this project raises on purpose."""


class ConfigError(SeatError, ValueError):
    """A parameter or configuration value is out of its domain; the message names the field."""


class CanLinkError(SeatError):
    """The CAN bus could not be opened or used; the message says what to do."""


def require(condition: bool, field: str, rule: str, value: object) -> None:
    """Raise `ConfigError` naming `field`, the violated `rule` and the offending `value`."""
    if not condition:
        raise ConfigError(f"{field}: must be {rule}, got {value!r}")


def require_finite_positive(field: str, value: float) -> None:
    """`value` must be a finite number > 0."""
    require(_is_finite(value) and value > 0.0, field, "a finite number > 0", value)


def require_finite(field: str, value: float) -> None:
    """`value` must be a finite number."""
    require(_is_finite(value), field, "a finite number", value)


def _is_finite(value: object) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and (
        value == value and value not in (float("inf"), float("-inf"))
    )
