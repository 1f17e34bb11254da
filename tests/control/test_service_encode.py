"""The control service's hand-written `cmd` JSON is the `Cmd` model's JSON."""

import json
import math

from hypothesis import given
from hypothesis import strategies as st

from soccer.kernel.messages import Cmd, cmd_json, decode, encode

finite = st.floats(allow_nan=False, allow_infinity=False, width=64)
stamp = st.floats(min_value=0.0, max_value=4e9, allow_nan=False)


@given(
    rid=st.integers(0, 31), seq=st.integers(0, 2**53), wl=finite, wr=finite, v=finite,
    w=finite, t=stamp, tc=st.one_of(stamp, st.just(math.nan)), stop=st.booleans(),
)
def test_cmd_json_decodes_to_the_same_cmd(rid, seq, wl, wr, v, w, t, tc, stop):
    raw = cmd_json(rid, seq, wl, wr, v, w, t, tc, stop)
    want = Cmd(
        robot_id=rid, seq=seq, omega_left=wl, omega_right=wr, v=v, omega=w, t_issue=t,
        t_capture=tc if math.isfinite(tc) else None, stop=stop,
    )
    assert decode(Cmd, raw) == want
    # same fields in the same order as the model's own encoding
    assert list(json.loads(raw)) == list(json.loads(encode(want)))
