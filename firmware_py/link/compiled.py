"""The DBC compiled at start-up into one plain-Python encoder and decoder per message.

cantools stays the only source of truth for the layout: `compile_database` reads each
message's signals from the cantools database (start bit, length, sign, scale, offset,
minimum, maximum) and generates, once, a decoder and an encoder whose shifts, masks, scales
and limits are constants in the code (as `collections.namedtuple` generates its class): no
dict, no `can.Message`, no per-signal loop at run time. The E2E profile 1 header is part of the
plan: the decoder reads the counter, the encoder fills counter and CRC (CRC-8 SAE J1850 over
the data id, low byte then high byte, then bytes 1..7; the data id's part of the CRC is
precomputed).

Before any frame is handled, `compile_database` checks every plan against cantools itself on
random payloads and values (decode equal, encode bit-identical) and refuses to start
(`ConfigError`) if one disagrees. tests/test_compiled.py does the same with hypothesis.

Semantics, identical to `FrameCodec` (firmware_py.link.codec), which the tools and tests use:
* `decode(data)`: the application signals' physical values (cantools' own arithmetic,
  raw * scale + offset), in DBC order; None when a signal is outside its DBC range, judged in
  raw units (no float rounding at the limits: a raw 24000 of scale 5e-6 is within +-0.12 m).
  The caller has checked the length and the CRC first (`crc_ok`).
* `encode(values, counter)`: a frame of the DBC length with counter and CRC; a value that is
  not a finite number or lies outside its DBC range raises `FrameEncodeError` naming the
  signal (cantools `strict=True`). `encode_clamped` saturates to the range first (sensors).
"""

from __future__ import annotations

import keyword
import math
import random
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from firmware_py.core.errors import ConfigError, FrameEncodeError
from firmware_py.link.e2e import COUNTER_MAX, CRC8_TABLE, E2E_SIGNALS, crc8_sae_j1850

CRC_SIGNAL = "CRC"
COUNTER_SIGNAL = "Counter"
_RESERVED = frozenset({"counter", "w", "r", "d"})  # the generated code's own names


@dataclass(frozen=True)
class SignalPlan:
    """One application signal's layout and limits, read from cantools."""

    name: str
    start: int
    length: int
    is_signed: bool
    scale: Any
    offset: Any
    conversion: str  # "identity", "integer" or "linear" (cantools' conversion classes)
    minimum: float
    maximum: float
    raw_min: int
    raw_max: int


@dataclass(frozen=True)
class MessagePlan:
    """A message compiled: generated `decode`, `encode`, `encode_clamped`, `crc_ok`."""

    name: str
    frame_id: int
    length: int
    signals: tuple[SignalPlan, ...]
    decode: Callable[[Any], tuple | None]
    encode: Callable[..., bytes]
    encode_clamped: Callable[..., bytes]
    crc_ok: Callable[[Any], bool]
    source: str

    @property
    def signal_names(self) -> tuple[str, ...]:
        return tuple(s.name for s in self.signals)

    def index(self, signal: str) -> int:
        """Position of `signal` in `decode`'s tuple and `encode`'s arguments."""
        return self.signal_names.index(signal)


def _base_conversion(conv: Any) -> Any:
    """A value-table signal's numeric conversion (the table only names values)."""
    return getattr(conv, "_conversion", conv) if type(conv).__name__ == \
        "NamedSignalConversion" else conv


def _conversion_kind(conv: Any) -> str:
    name = type(_base_conversion(conv)).__name__
    if name == "IdentityConversion":
        return "identity"
    if name == "LinearIntegerConversion":
        return "integer"
    if name == "LinearConversion":
        return "linear"
    raise ConfigError(f"conversion {name}: not supported by the compiled codec")


def _raw_limits(sig: Any) -> tuple[int, int]:
    """The raw range of a signal's DBC limits, judged in raw units: a raw value is in range
    when its physical value lies within [minimum, maximum] to half an LSB (so a limit written
    on the signal's grid, 0.12 m at 5e-6 m per bit, is the raw 24000 however the float
    product rounds), and it fits the field."""
    lo = -(1 << (sig.length - 1)) if sig.is_signed else 0
    hi = (1 << (sig.length - 1)) - 1 if sig.is_signed else (1 << sig.length) - 1
    conv = _base_conversion(sig.conversion)
    scale, offset = conv.scale, conv.offset
    if scale < 0:
        raise ConfigError(f"{sig.name}: a negative scale is not supported")
    if sig.minimum is not None:
        lo = max(lo, math.ceil((sig.minimum - offset) / scale - 0.5))
    if sig.maximum is not None:
        hi = min(hi, math.floor((sig.maximum - offset) / scale + 0.5))
    return lo, hi


def _signal_plan(sig: Any) -> SignalPlan:
    kind = _conversion_kind(sig.conversion)
    raw_min, raw_max = _raw_limits(sig)
    return SignalPlan(sig.name, int(sig.start), int(sig.length), bool(sig.is_signed),
                      sig.conversion.scale, sig.conversion.offset, kind,
                      float(sig.minimum if sig.minimum is not None else -math.inf),
                      float(sig.maximum if sig.maximum is not None else math.inf),
                      raw_min, raw_max)


def _require_supported(message: Any) -> None:
    if message.is_multiplexed() or message.length > 8 or message.length < 2:
        raise ConfigError(f"{message.name}: the compiled codec takes classic, non-multiplexed "
                          f"frames of 2..8 bytes")
    for s in message.signals:
        if s.byte_order != "little_endian" or s.is_float or s.is_multiplexer \
                or s.multiplexer_ids is not None:
            raise ConfigError(f"{message.name}.{s.name}: the compiled codec takes Intel, "
                              f"integer, non-multiplexed signals")
    sig = {s.name: s for s in message.signals}
    crc, counter = sig.get(CRC_SIGNAL), sig.get(COUNTER_SIGNAL)
    if not (crc is not None and crc.start == 0 and crc.length == 8 and counter is not None
            and counter.start == 8 and counter.length == 4):
        raise ConfigError(f"{message.name}: must carry the E2E header (CRC 0|8, Counter 8|4, "
                          f"Intel)")


def _scaled_expr(s: SignalPlan, raw: str) -> str:
    if s.conversion == "identity":
        return raw
    return f"{raw} * {s.scale!r} + {s.offset!r}"


def _raw_expr(s: SignalPlan, value: str) -> str:
    """cantools' numeric_scaled_to_raw, per conversion class (x - 0 is x exactly, so an offset
    of 0 is left out)."""
    if s.conversion == "identity":
        return f"round({value})"
    if s.conversion == "integer":
        return f"_int_raw({value}, {s.scale!r}, {s.offset!r})"
    shifted = value if s.offset == 0 else f"({value} - {s.offset!r})"
    return f"round({shifted} / {s.scale!r})"


def _int_raw(value: float, scale: int, offset: int) -> int:
    raw = value - offset
    quotient, remainder = divmod(raw, scale)
    return round(quotient if remainder == 0 else raw / scale)


def _generate(message: Any, plans: tuple[SignalPlan, ...]) -> str:
    n = int(message.length)
    init = crc8_sae_j1850(bytes((message.frame_id & 0xFF, message.frame_id >> 8)))
    init ^= 0xFF  # the register after the data id (continue the CRC from here)
    lines = [f"# {message.name} (0x{message.frame_id:03X}), {n} bytes, generated from the DBC"]
    # crc_ok: the CRC over bytes 1..n-1, unrolled
    expr = f"{init}"
    for i in range(1, n):
        expr = f"_T[{expr} ^ d[{i}]]"
    lines += ["def crc_ok(d):", f"    return ({expr} ^ 0xFF) == d[0]", ""]
    # decode
    lines += ["def decode(d):", "    w = _from_bytes(d, 'little')"]
    outs = []
    for k, s in enumerate(plans):
        mask = (1 << s.length) - 1
        lines.append(f"    r{k} = (w >> {s.start}) & {mask:#x}")
        if s.is_signed:
            lines.append(f"    if r{k} & {1 << (s.length - 1):#x}:")
            lines.append(f"        r{k} -= {1 << s.length:#x}")
        lines.append(f"    if not {s.raw_min} <= r{k} <= {s.raw_max}:")
        lines.append("        return None")
        outs.append(_scaled_expr(s, f"r{k}"))
    lines.append(f"    return ({', '.join(outs)}{',' if len(outs) == 1 else ''})")
    lines.append("")
    # encode / encode_clamped: the parameters are the signals' own names (callers may pass
    # them by keyword, whatever the DBC's order), then the counter
    args = ", ".join(s.name for s in plans)
    for clamped in (False, True):
        fname = "encode_clamped" if clamped else "encode"
        lines.append(f"def {fname}({args}{', ' if args else ''}counter):")
        lines.append(f"    if not (counter.__class__ is int and 0 <= counter <= {COUNTER_MAX}):")
        lines.append(f"        raise _Err('{message.name}.Counter: must be in 0..{COUNTER_MAX}, "
                     f"got %r' % (counter,))")
        lines.append("    w = counter << 8")
        for s in plans:
            v = s.name
            if clamped:  # a sensor saturates at its rail; NaN and inf are bugs, not readings
                lines.append(f"    if not {v} - {v} == 0:")
                lines.append(f"        raise _Err('{message.name}.{s.name}: must be a finite "
                             f"number, got %r' % ({v},))")
                lines.append(f"    {v} = {s.minimum!r} if {v} < {s.minimum!r} else "
                             f"{s.maximum!r} if {v} > {s.maximum!r} else {v}")
            else:  # the range test refuses NaN and inf too (every comparison with NaN fails)
                lines.append(f"    if not {s.minimum!r} <= {v} <= {s.maximum!r}:")
                lines.append(f"        raise _Err(_range_message('{message.name}.{s.name}', "
                             f"{s.minimum!r}, {s.maximum!r}, {v}))")
            lines.append(f"    r = {_raw_expr(s, v)}")
            lo = -(1 << (s.length - 1)) if s.is_signed else 0
            hi = (1 << (s.length - 1)) - 1 if s.is_signed else (1 << s.length) - 1
            lines.append(f"    if not {lo} <= r <= {hi}:")
            lines.append(f"        raise _Err('{message.name}.{s.name}: raw value %d does not "
                         f"fit {s.length} bits' % r)")
            lines.append(f"    w |= (r & {(1 << s.length) - 1:#x}) << {s.start}")
        crc = f"{init}"
        for i in range(1, n):
            crc = f"_T[{crc} ^ ((w >> {8 * i}) & 0xFF)]"
        lines.append(f"    w |= {crc} ^ 0xFF")
        lines.append(f"    return w.to_bytes({n}, 'little')")
        lines.append("")
    return "\n".join(lines)


def _range_message(where: str, lo: float, hi: float, value: object) -> str:
    if not (isinstance(value, (int, float)) and value == value and value - value == 0):
        return f"{where}: must be a finite number, got {value!r}"
    return f"{where}: must be within [{lo:g}, {hi:g}], got {value!r}"


def compile_message(message: Any) -> MessagePlan:
    """The plan of one cantools message (generated once; see the module docstring).

    Raises:
        ConfigError: the message uses a layout the compiled codec does not take.
    """
    _require_supported(message)
    plans = tuple(_signal_plan(s) for s in message.signals if s.name not in E2E_SIGNALS)
    for s in plans:
        if not s.name.isidentifier() or keyword.iskeyword(s.name) or s.name in _RESERVED:
            raise ConfigError(f"{message.name}.{s.name}: the compiled codec needs signal names "
                              f"that are Python identifiers (and not {sorted(_RESERVED)})")
    source = _generate(message, plans)
    namespace: dict[str, Any] = {"_T": CRC8_TABLE, "_from_bytes": int.from_bytes,
                                 "_Err": FrameEncodeError, "_range_message": _range_message,
                                 "_int_raw": _int_raw}
    exec(compile(source, f"<dbc {message.name}>", "exec"), namespace)  # noqa: S102
    return MessagePlan(message.name, int(message.frame_id), int(message.length), plans,
                       namespace["decode"], namespace["encode"], namespace["encode_clamped"],
                       namespace["crc_ok"], source)


def _cross_check(message: Any, plan: MessagePlan, rng: random.Random, n: int) -> None:
    """Decode equal and encode bit-identical to cantools on `n` random payloads, plus every
    signal at its raw limits; raises ConfigError naming the first disagreement."""
    from firmware_py.link.e2e import e2e_p1_crc

    def frame_from(payload: bytes) -> bytes:
        return bytes((e2e_p1_crc(plan.frame_id, payload[1:]),)) + payload[1:]

    payloads = [bytes(rng.getrandbits(8) for _ in range(plan.length)) for _ in range(n)]
    for s in plan.signals:  # a payload with the signal at each raw limit, others at zero
        for raw in (s.raw_min, s.raw_max):
            w = (raw & ((1 << s.length) - 1)) << s.start
            payloads.append(w.to_bytes(plan.length, "little"))
    for payload in payloads:
        data = frame_from(payload)
        if not plan.crc_ok(data):
            raise ConfigError(f"{plan.name}: compiled CRC disagrees with e2e.e2e_p1_crc")
        ref = message.decode(data, decode_choices=False, scaling=True)
        mine = plan.decode(data)
        in_range = all(s.minimum - 0.5 * s.scale <= ref[s.name] <= s.maximum + 0.5 * s.scale
                       for s in plan.signals)
        if not in_range:
            if mine is not None:
                raise ConfigError(f"{plan.name}: compiled decoder accepts {data.hex()}, which "
                                  f"is outside the DBC range")
            continue
        if mine is None or any(mine[k] != ref[s.name] or type(mine[k]) is not type(ref[s.name])
                               for k, s in enumerate(plan.signals)):
            raise ConfigError(f"{plan.name}: compiled decoder disagrees with cantools on "
                              f"{data.hex()}: {mine} != {ref}")
        counter = data[1] & 0x0F
        if counter > COUNTER_MAX:
            continue
        values = [min(max(ref[s.name], s.minimum), s.maximum) for s in plan.signals]
        mine_bytes = plan.encode(*values, counter)
        named = {s.name: v for s, v in zip(plan.signals, values, strict=True)}
        ref_bytes = bytes(message.encode({**named, CRC_SIGNAL: 0, COUNTER_SIGNAL: counter},
                                         scaling=True, padding=False, strict=True))
        ref_bytes = frame_from(ref_bytes)
        if mine_bytes != ref_bytes:
            raise ConfigError(f"{plan.name}: compiled encoder disagrees with cantools for "
                              f"{values}: {mine_bytes.hex()} != {ref_bytes.hex()}")


def compile_database(db: Any, *, check_payloads: int = 32,
                     seed: int = 0) -> dict[str, MessagePlan]:
    """Every message of a cantools database compiled, each checked against cantools.

    Raises:
        ConfigError: a message the compiled codec cannot take, or a plan that disagrees with
            cantools (the process must not start with a codec it cannot trust).
    """
    rng = random.Random(seed)
    plans: dict[str, MessagePlan] = {}
    for message in db.messages:
        plan = compile_message(message)
        _cross_check(message, plan, rng, check_payloads)
        plans[plan.name] = plan
    return plans


def plan_by_id(plans: dict[str, MessagePlan]) -> dict[int, MessagePlan]:
    return {p.frame_id: p for p in plans.values()}


def values_of(plan: MessagePlan, signals: dict[str, Any]) -> Sequence[Any]:
    """A signal dict as `encode`'s positional values (tools and tests; not the hot path).

    Raises:
        FrameEncodeError: a signal missing or unknown (names them).
    """
    expected = set(plan.signal_names)
    if set(signals) != expected:
        missing, unknown = sorted(expected - set(signals)), sorted(set(signals) - expected)
        raise FrameEncodeError(f"{plan.name}: signals must be exactly {sorted(expected)}"
                               + (f"; missing {missing}" if missing else "")
                               + (f"; unknown {unknown}" if unknown else ""))
    return [signals[n] for n in plan.signal_names]
