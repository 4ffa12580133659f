"""``DFA.from_json`` on trusted, malformed and hostile input (issue 8).

Only :class:`SpecError` ever comes out, values that would change the
language are refused, and the work is linear in the input.  A Hypothesis
property mutates real ``to_json`` output: the result is either a
``SpecError`` or a DFA, and an unmutated input gives back the same DFA.
"""

from __future__ import annotations

import copy
import json
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from rlaf_spec import DFA, SpecError, compile
from rlaf_spec.dfa import DEFAULT_MAX_STATES
from tests.strategies import formulas

BASE = compile("seq(a, b) & G !c", name="t").to_json()


def edit(**changes: Any) -> dict[str, Any]:
    data = copy.deepcopy(BASE)
    for key, value in changes.items():
        if value is _DROP:
            data.pop(key, None)
        else:
            data[key] = value
    return data


_DROP = object()


def test_round_trip_keeps_everything() -> None:
    dfa = compile("seq(a, b) & G !c", name="t")
    back = DFA.from_json(json.loads(json.dumps(dfa.to_json())))
    assert back == dfa and back.name == "t" and back.to_json() == dfa.to_json()


HOSTILE = {
    "accepting out of range": edit(accepting=[99]),
    "accepting negative": edit(accepting=[-1]),
    "accepting a string": edit(accepting="2"),
    "accepting a bool": edit(accepting=[True]),
    "initial negative": edit(initial=-1),
    "initial too big": edit(initial=5),
    "initial a float": edit(initial=0.0),
    "states zero": edit(states=0),
    "states infinite": edit(states=float("inf")),
    "states nan": edit(states=float("nan")),
    "states a float": edit(states=3.0),
    "states huge": edit(states=1_000_000_000),
    "states a bool": edit(states=True),
    "states a string": edit(states="3"),
    "props a string": edit(props="abc"),
    "props duplicated": edit(props=["a", "a", "b", "c"]),
    "props not names": edit(props=["a", "b", "c d"]),
    "props a keyword": edit(props=["a", "b", "true"]),
    "props numbers": edit(props=[1, 2]),
    "props missing": edit(props=_DROP),
    "transitions missing": edit(transitions=_DROP),
    "transitions not a list": edit(transitions={"src": 0}),
    "src a float": edit(transitions=[dict(t, src=t["src"] + 0.9) for t in BASE["transitions"]]),
    "src a bool": edit(transitions=[dict(t, src=True) for t in BASE["transitions"]]),
    "dst out of range": edit(transitions=[dict(t, dst=7) for t in BASE["transitions"]]),
    "guard not a string": edit(transitions=[dict(t, guard=1) for t in BASE["transitions"]]),
    "guard unknown prop": edit(transitions=[dict(t, guard="zz") for t in BASE["transitions"]]),
    "guard temporal": edit(transitions=[dict(t, guard="X a") for t in BASE["transitions"]]),
    "guard unbalanced": edit(transitions=[dict(t, guard="(a") for t in BASE["transitions"]]),
    "guard empty": edit(transitions=[dict(t, guard="") for t in BASE["transitions"]]),
    "guards overlap": edit(transitions=BASE["transitions"] + [
        {"src": 0, "dst": 2, "guard": "true"}]),
    "guards leave a gap": edit(transitions=BASE["transitions"][1:]),
    "transition not an object": edit(transitions=[[0, 1, "a"]]),
    "exclusive unknown prop": edit(exclusive=[["a", "zz"]]),
    "exclusive not a list": edit(exclusive="ab"),
    "name a number": edit(name=5),
    "name a list": edit(name=["t"]),
    "not an object": ["props"],
    "null": None,
    "a number": 5,
}


@pytest.mark.parametrize("data", HOSTILE.values(), ids=HOSTILE.keys())
def test_hostile_input_is_a_spec_error(data: Any) -> None:
    with pytest.raises(SpecError):
        DFA.from_json(data)


def test_states_are_bounded_by_max_states() -> None:
    with pytest.raises(SpecError, match="states"):
        DFA.from_json(edit(states=DEFAULT_MAX_STATES + 1))
    with pytest.raises(SpecError, match="states"):
        DFA.from_json(BASE, max_states=2)


def test_long_chain_is_linear() -> None:
    # 100,000 states in a chain (the previous reader was quadratic: 30,000 took 405 s).
    n = 100_000
    data = {"name": None, "props": ["a"], "states": n, "initial": 0, "accepting": [n - 1],
            "transitions": [{"src": q, "dst": min(q + 1, n - 1), "guard": "a"} for q in range(n)]
            + [{"src": q, "dst": q, "guard": "!a"} for q in range(n)]}
    dfa = DFA.from_json(data)
    assert dfa.states == n
    assert dfa.accepts([{"a"}] * (n - 1)) and not dfa.accepts([{"a"}] * (n - 2))


def test_deep_guard_is_not_recursive() -> None:
    data = edit()
    data["transitions"] = [dict(t, guard="(" * 50_000 + t["guard"] + ")" * 50_000)
                           for t in BASE["transitions"]]
    assert DFA.from_json(data) == DFA.from_json(BASE)


def test_unreachable_states_are_dropped() -> None:
    n = BASE["states"]
    data = edit(states=n + 1)
    data["transitions"] = data["transitions"] + [{"src": n, "dst": n, "guard": "true"}]
    data["accepting"] = data["accepting"] + [n]
    assert DFA.from_json(data) == DFA.from_json(BASE)


# -- mutation property ----------------------------------------------------------------

_JSON = st.recursive(
    st.none() | st.booleans() | st.integers(-3, 10) | st.floats(allow_nan=True)
    | st.text(max_size=5),
    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=5), inner,
                                                               max_size=3),
    max_leaves=6)


@st.composite
def mutated(draw: st.DrawFn) -> tuple[dict[str, Any], dict[str, Any], bool]:
    dfa = compile(draw(formulas(("a", "b", "c"), max_depth=3)), props=("a", "b", "c"))
    original = dfa.to_json()
    data = copy.deepcopy(original)
    changed = False
    for _ in range(draw(st.integers(0, 3))):
        changed = True
        where = draw(st.sampled_from(["top", "transition", "drop", "guard"]))
        if where == "top":
            data[draw(st.sampled_from(sorted(data) + ["exclusive", "extra"]))] = draw(_JSON)
        elif where == "drop" and data:
            data.pop(draw(st.sampled_from(sorted(data))))
        elif isinstance(data.get("transitions"), list) and data["transitions"]:
            ts = data["transitions"]
            i = draw(st.integers(0, len(ts) - 1))
            if where == "guard" and isinstance(ts[i], dict):
                ts[i]["guard"] = draw(st.sampled_from(
                    ["a", "!a", "a &", "a | b", "true", "false", "(", "a -> b", "x", "a<->b"]))
            elif isinstance(ts[i], dict) and ts[i]:
                ts[i][draw(st.sampled_from(sorted(ts[i])))] = draw(_JSON)
    return original, data, changed


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(mutated())
def test_mutated_json_gives_a_spec_error_or_a_dfa(case) -> None:
    original, data, changed = case
    try:
        back = DFA.from_json(data)
    except SpecError:
        assert changed, "an unmutated to_json() output was refused"
        return
    assert isinstance(back, DFA)
    if not changed:
        assert back == DFA.from_json(original)
        assert back.to_json() == original
