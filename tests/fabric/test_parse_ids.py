"""`soccer.fabric.bus.parse_ids`: every id spec is checked before anything is allocated."""

from __future__ import annotations

import time
import tracemalloc

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from soccer.fabric.bus import MAX_ID_SPEC_CHARS, parse_ids
from soccer.kernel.messages import MAX_ROBOTS

HOSTILE = [
    "0-99999999999",
    "0-3000000",
    "0-" + "9" * 200,
    ",".join(["0-31"] * 50),  # 249 chars: long but valid
    "1-" * 120,
    "0-31," * 60,  # over the length limit
    "9" * 5000,
    "x" * 100_000,
]


def test_valid_specs_keep_their_meaning():
    assert parse_ids("0-3,7,9-10") == [0, 1, 2, 3, 7, 9, 10]
    assert parse_ids(" 3 , 1-2 ,") == [1, 2, 3]
    assert parse_ids("0-31") == list(range(MAX_ROBOTS))
    assert parse_ids("5,5,4-5") == [4, 5]


@pytest.mark.parametrize("spec, words", [
    ("", "no robot ids"), (",", "no robot ids"), ("32", "must be 0..31"),
    ("0-40", "must be 0..31"), ("0-99999999999", "must be 0..31"), ("3-1", "start after end"),
    ("-1", "bad id"), ("1.0", "bad id"), ("1e3", "bad id"), ("0x1", "bad id"), ("1_0", "bad id"),
    ("\u0663", "bad id"), ("a-b", "bad id"), ("1--2", "bad id"), ("\ud800", "bad id"),
    ("9" * 5000, "too long"),
])  # fmt: skip
def test_bad_specs_say_why(spec, words):
    with pytest.raises(ValueError, match=words):
        parse_ids(spec)


def test_a_non_string_is_a_value_error():
    with pytest.raises(ValueError, match="string"):
        parse_ids(7)  # type: ignore[arg-type]


@pytest.mark.parametrize("spec", HOSTILE)
def test_hostile_spec_allocates_next_to_nothing(spec):
    """Peak traced memory of one call, whatever the spec: bounded by the 32 ids."""
    tracemalloc.start()
    try:
        parse_ids(spec)
    except ValueError:
        pass
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert peak < 64 * 1024, (spec[:40], peak)


def test_memory_bound_table(capsys):
    """Prints the measured peak per hostile spec (docs/web.md): `pytest -s -k table`."""
    for spec in HOSTILE:
        tracemalloc.start()
        t0 = time.perf_counter()
        try:
            parse_ids(spec)
            outcome = "ok"
        except ValueError:
            outcome = "ValueError"
        dt = time.perf_counter() - t0
        _, peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
        label = spec if len(spec) <= 24 else f"{spec[:16]}... ({len(spec)} chars)"
        print(f"| `{label}` | {outcome} | {peak} B | {dt * 1e6:.0f} us |")
    assert MAX_ID_SPEC_CHARS == 256


@settings(max_examples=300, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 31), st.integers(0, 31)), min_size=1, max_size=8))
def test_ranges_round_trip(pairs):
    spec = ",".join(f"{min(a, b)}-{max(a, b)}" if a != b else str(a) for a, b in pairs)
    expect = sorted({i for a, b in pairs for i in range(min(a, b), max(a, b) + 1)})
    assert parse_ids(spec) == expect


@settings(max_examples=300, deadline=None)
@given(st.text(max_size=300))
def test_any_text_gives_ids_in_range_or_a_value_error(spec):
    try:
        ids = parse_ids(spec)
    except ValueError:
        return
    assert ids and all(0 <= i < MAX_ROBOTS for i in ids) and ids == sorted(set(ids))
