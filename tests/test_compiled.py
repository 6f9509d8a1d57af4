"""The compiled codec against cantools, on random payloads and values (hypothesis).

cantools is the source of truth for the layout (firmware_py/link/compiled.py): the compiled
decoder must give cantools' physical values (type included) for every in-range payload and
refuse every out-of-range one, and the compiled encoder must give cantools' bytes
bit-for-bit. The CRC here is cantools' frame with the E2E profile 1 CRC computed by a
bitwise CRC-8 SAE J1850 written in the tests (tests/test_fuzz_independent.py), not the
project's table.
"""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

# the independent fuzzer's own bitwise CRC-8 and E2E protection (no project code in them)
from test_fuzz_independent import protect as with_crc

from firmware_py.core.errors import FrameEncodeError
from firmware_py.link.codec import load_database
from firmware_py.link.compiled import compile_database, compile_message

DB = load_database()
# compiled without the start-up cross-check, so these tests judge the generated code alone
PLANS = {m.name: compile_message(m) for m in DB.messages}
MESSAGES = [m for m in DB.messages if m.name in PLANS]


def app_signals(message):
    return [s for s in message.signals if s.name not in ("CRC", "Counter")]


def in_range(message, decoded: dict) -> bool:
    return all(s.minimum - 0.5 * s.scale <= decoded[s.name] <= s.maximum + 0.5 * s.scale
               for s in app_signals(message))


def test_every_message_is_compiled_and_passes_the_start_up_check():
    assert set(compile_database(DB)) == {m.name for m in DB.messages}


@pytest.mark.parametrize("message", MESSAGES, ids=lambda m: m.name)
@settings(max_examples=120, deadline=None)
@given(data=st.data())
def test_decode_equals_cantools(message, data):
    plan = PLANS[message.name]
    payload = data.draw(st.binary(min_size=message.length, max_size=message.length))
    frame = with_crc(message.frame_id, payload)
    assert plan.crc_ok(frame)
    assert not plan.crc_ok(bytes((frame[0] ^ 0x01,)) + frame[1:])
    ref = message.decode(frame, decode_choices=False, scaling=True)
    mine = plan.decode(frame)
    if not in_range(message, ref):
        assert mine is None
        return
    assert mine is not None
    for value, sig in zip(mine, app_signals(message), strict=True):
        assert value == ref[sig.name], sig.name
        assert type(value) is type(ref[sig.name]), sig.name


@pytest.mark.parametrize("message", MESSAGES, ids=lambda m: m.name)
@settings(max_examples=120, deadline=None)
@given(data=st.data())
def test_encode_is_bit_identical_to_cantools(message, data):
    plan = PLANS[message.name]
    values = []
    for sig in app_signals(message):
        if sig.scale == 1 and sig.offset == 0 and not sig.is_float:
            values.append(data.draw(st.integers(int(sig.minimum), int(sig.maximum))))
        else:
            values.append(data.draw(st.floats(sig.minimum, sig.maximum, allow_nan=False)))
    counter = data.draw(st.integers(0, 14))
    mine = plan.encode(*values, counter)
    named = {s.name: v for s, v in zip(app_signals(message), values, strict=True)}
    ref = message.encode({**named, "CRC": 0, "Counter": counter}, scaling=True,
                         padding=False, strict=True)
    assert mine == with_crc(message.frame_id, bytes(ref))


@pytest.mark.parametrize("message", MESSAGES, ids=lambda m: m.name)
@settings(max_examples=50, deadline=None)
@given(data=st.data())
def test_encode_refuses_what_cantools_refuses(message, data):
    plan = PLANS[message.name]
    sigs = app_signals(message)
    k = data.draw(st.integers(0, len(sigs) - 1))
    bad = data.draw(st.sampled_from([math.nan, math.inf, -math.inf,
                                     sigs[k].maximum + max(abs(sigs[k].maximum), 1.0),
                                     sigs[k].minimum - max(abs(sigs[k].minimum), 1.0)]))
    values = [s.minimum for s in sigs]
    values[k] = bad
    with pytest.raises(FrameEncodeError, match=sigs[k].name):
        plan.encode(*values, 0)
