"""Declared parameters, ROS-free.

- :class:`Param`: one parameter's declaration (name, default, description, range).
- :class:`Gain`: a declared gain the GA may tune, with the range it searches.
- A law's parameters as one typed dataclass: each field is written once with
  :func:`param` (default, description, range), :func:`declared` derives the node's
  declarations from the fields and :func:`from_values` turns the values the node holds
  (``{name: value}``) into one instance, which the law's ``build`` takes.

A field's default gives the parameter's type as rclpy infers it: float -> double, int ->
integer, bool, str, and a tuple -> an array of its elements' type (declared as a list,
held in the dataclass as a tuple).
"""
from __future__ import annotations

from dataclasses import dataclass, field, fields, is_dataclass

_KEY = "quad_core.param"      # the field metadata that holds the declaration


@dataclass
class Param:
    """One declared parameter: default (its type is the parameter's type), description with
    its unit, optional range (inclusive) and read-only flag."""

    name: str
    default: object
    description: str
    low: float | None = None
    high: float | None = None
    read_only: bool = False


@dataclass(frozen=True)
class Gain:
    """A gain the GA may tune: a declared double parameter (or elements ``index`` of a
    declared double array, all set to the same value), searched in [low, high] (inside the
    parameter's declared range); ``axis`` (x, y or z) when it acts on one axis only."""

    param: str
    low: float
    high: float
    axis: str = ""
    index: tuple = ()

    @property
    def name(self) -> str:
        return self.param + (f"[{','.join(map(str, self.index))}]" if self.index else "")


def param(default, description: str, low: float | None = None, high: float | None = None,
          read_only: bool = False):
    """A dataclass field that is a declared parameter (a list default is kept as a tuple)."""
    if isinstance(default, list):
        default = tuple(default)
    return field(default=default, metadata={_KEY: (description, low, high, read_only)})


def _fields(cls) -> list:
    if not is_dataclass(cls):
        raise TypeError(f"{cls!r} is not a dataclass")
    out = list(fields(cls))
    missing = [f.name for f in out if _KEY not in f.metadata]
    if missing:
        raise TypeError(f"{cls.__name__}: fields {missing} are not declared with param()")
    return out


def declared(cls) -> list:
    """The :class:`Param` declarations of the parameters dataclass ``cls``, in field order."""
    return [Param(f.name, list(f.default) if isinstance(f.default, tuple) else f.default,
                  *f.metadata[_KEY]) for f in _fields(cls)]


def from_values(cls, values):
    """An instance of ``cls`` from ``{name: value}`` (arrays of any sequence type become
    tuples); KeyError names a parameter ``values`` lacks."""
    kw = {}
    for f in _fields(cls):
        v = values[f.name]
        kw[f.name] = tuple(v) if isinstance(f.default, tuple) else v
    return cls(**kw)


def values_of(obj) -> dict:
    """``{name: value}`` of a parameters dataclass instance (arrays as lists)."""
    return {f.name: list(v) if isinstance(v := getattr(obj, f.name), tuple) else v
            for f in _fields(type(obj))}
