"""Property-based: the CSV loader refuses malformed input with InputError, never a traceback."""

from __future__ import annotations

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from heli_id.errors import InputError
from heli_id.io.csv import load_csv

cell = st.one_of(st.floats(allow_nan=True, allow_infinity=True).map(repr),
                 st.text(alphabet="0123456789.-+eE abc,;#[]\t\"'", max_size=8),
                 st.sampled_from(["", "nan", "1e400", "--1", "[deg]"]))
header = st.lists(st.sampled_from(["t", "u1", "y_elev", "elev [deg]", "t [ms]", "x [zz]",
                                   "", "u1", "angle [rad]", "#c"]), min_size=1, max_size=4)


@st.composite
def documents(draw):
    h = draw(header)
    rows = draw(st.lists(st.lists(cell, min_size=0, max_size=len(h) + 1), max_size=6))
    meta = draw(st.lists(st.text(alphabet="abc: [g]=0123.", max_size=12), max_size=3))
    sep = draw(st.sampled_from([",", ";", "\t"]))
    lines = [f"# {m}" for m in meta] + [sep.join(h)] + [sep.join(r) for r in rows]
    return "\n".join(lines).encode()


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(documents())
def test_loader_never_raises_anything_but_input_error(data):
    try:
        rec = load_csv("fuzz.csv", data)
    except InputError as e:
        assert "\n" not in str(e) and str(e).startswith("fuzz.csv")
        return
    for name in rec.columns:
        try:
            rec.signal(name)
        except InputError:
            pass


@settings(max_examples=100, deadline=None)
@given(st.binary(max_size=200))
def test_arbitrary_bytes(data):
    try:
        load_csv("bytes.csv", data)
    except InputError:
        pass
