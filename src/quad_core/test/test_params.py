"""A law's parameters as one dataclass (quad_core.params) and the loops' registry
(quad_core.contract.registered_loops) on stand-in entry points."""
from __future__ import annotations

from dataclasses import dataclass, field
from types import SimpleNamespace

import pytest

from quad_core import contract as C
from quad_core.params import Param, declared, from_values, param, values_of


@dataclass(frozen=True)
class Law:
    gain: float = param(2.0, "1/s, a gain", 0.0, 10.0)
    steps: int = param(3, "a count", 1, 9)
    on: bool = param(True, "a switch")
    mode: str = param("euler", "a mode", read_only=True)
    limits: tuple = param([1.0, 2.0], "N m, a bound per axis")


def test_the_fields_are_the_declarations():
    assert declared(Law) == [
        Param("gain", 2.0, "1/s, a gain", 0.0, 10.0), Param("steps", 3, "a count", 1, 9),
        Param("on", True, "a switch"), Param("mode", "euler", "a mode", read_only=True),
        Param("limits", [1.0, 2.0], "N m, a bound per axis")]
    assert Law().limits == (1.0, 2.0)            # held as a tuple, declared as a list


def test_values_become_one_instance_and_back():
    import array
    v = {"gain": 4.0, "steps": 5, "on": False, "mode": "zoh",
         "limits": array.array("d", [3.0, 4.0])}          # what rclpy hands a double array
    p = from_values(Law, v)
    assert p == Law(4.0, 5, False, "zoh", (3.0, 4.0))
    assert values_of(p) == {**v, "limits": [3.0, 4.0]}
    with pytest.raises(KeyError, match="limits"):
        from_values(Law, {k: x for k, x in v.items() if k != "limits"})


def test_a_field_that_is_no_declared_parameter_is_refused():
    @dataclass
    class Half:
        gain: float = param(1.0, "a gain")
        other: float = field(default=0.0)
    with pytest.raises(TypeError, match="other"):
        declared(Half)
    with pytest.raises(TypeError, match="not a dataclass"):
        declared(dict)


# -- the registry ----------------------------------------------------------------------
def make_loop(role, name, node, study=False):
    return C.Loop(role, name, f"pkg_{node}", "exe", node, Law, lambda p: ("law", p),
                  study=study)


def entry_point(name, obj):
    return SimpleNamespace(name=name, value=f"pkg_{name}.loops:LOOP", load=lambda: obj)


def broken(name):
    def load():
        raise ImportError("No module named 'osqp'")
    return SimpleNamespace(name=name, value=f"pkg_{name}.loops:LOOP", load=load)


@pytest.fixture
def registry(monkeypatch):
    """Stand-in entry points of group quad_core.loops: ``registry(*loops)``."""
    import importlib.metadata

    def install(*eps):
        def entry_points(group):
            assert group == C.LOOP_GROUP
            return list(eps)
        monkeypatch.setattr(importlib.metadata, "entry_points", entry_points)
        C.registered_loops.cache_clear()
        return C.registered_loops()
    yield install
    C.registered_loops.cache_clear()


STUDY = (make_loop(C.POSITION_LOOP, "bs", "bs", study=True),
         make_loop(C.ATTITUDE_LOOP, "mpc", "mpc", study=True))


def test_the_registered_loops_are_what_the_contract_offers(registry):
    extra = make_loop(C.POSITION_LOOP, "alt", "alt_position")
    loops = registry(*(entry_point(lp.node, lp) for lp in (extra, *STUDY)))
    assert [lp.name for lp in loops] == ["mpc", "bs", "alt"]   # by role, the study's first
    assert C.loop_names(C.POSITION_LOOP) == ["bs", "alt"]
    assert C.DEFAULT_LOOPS == {C.POSITION_LOOP: "bs", C.ATTITUDE_LOOP: "mpc"}
    assert C.LOOPS == loops
    assert C.loop_of_node("alt_position") is extra and C.loop_of_node("plant") is None
    with pytest.raises(ValueError, match=r"no position loop 'x' \(one of bs, alt\)"):
        C.loop(C.POSITION_LOOP, "x")
    assert C.publishers()["thrust"] == "bs"
    assert C.publishers("alt")["thrust"] == "alt_position"


def test_a_loop_builds_its_law_from_the_declared_values(registry):
    registry(*(entry_point(lp.node, lp) for lp in STUDY))
    kind, p = C.loop(C.POSITION_LOOP, "bs").law({x.name: x.default for x in declared(Law)})
    assert kind == "law" and p == Law()


@pytest.mark.parametrize("eps, why", [
    ([entry_point("bs", "not a loop")], "is not a Loop"),
    ([broken("bs")], "bs = pkg_bs.loops:LOOP cannot be loaded: ImportError: No module named"),
    ([entry_point("other", STUDY[0])], "is not a Loop of node 'other'"),
    ([entry_point("bs", STUDY[0]), entry_point("bs", STUDY[0])], "two loops register node bs"),
    ([entry_point("bs", STUDY[0]),
      entry_point("bs2", make_loop(C.POSITION_LOOP, "bs", "bs2"))], "two loops register loop"),
])
def test_a_wrong_registration_is_refused_with_the_reason(registry, eps, why):
    with pytest.raises(RuntimeError, match=why):
        registry(*eps)


def test_no_study_loop_registered_says_how_to_get_one(registry):
    registry(entry_point("bs", STUDY[0]))
    with pytest.raises(RuntimeError, match=r"0 attitude loops of the study .*\(\./quad setup\)"):
        C.DEFAULT_LOOPS
