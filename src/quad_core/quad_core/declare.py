"""Declaring parameters on a node: their descriptors (description, range, read-only) and
an all-or-nothing validation of every change (``ros2 param set`` is refused with the
reason)."""
from __future__ import annotations

import math

from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                SetParametersResult)


def declare(node, params: list, validate, apply) -> dict:
    """Declare ``params`` on ``node`` and install an all-or-nothing validation.

    validate(values: dict) -> None raises ValueError with the reason when the combination is
    not acceptable; apply(values: dict) is called with the full set after a change is
    accepted. Returns the current values. A set of several parameters is checked as a whole:
    either all are accepted or none is.
    """
    for p in params:
        d = ParameterDescriptor(description=p.description, read_only=p.read_only)
        if p.low is not None and isinstance(p.default, float):
            d.floating_point_range = [FloatingPointRange(from_value=float(p.low),
                                                         to_value=float(p.high), step=0.0)]
        elif p.low is not None and isinstance(p.default, int) \
                and not isinstance(p.default, bool):
            d.integer_range = [IntegerRange(from_value=int(p.low), to_value=int(p.high),
                                            step=1)]
        node.declare_parameter(p.name, p.default, d)
    names = [p.name for p in params]
    values = {n: node.get_parameter(n).value for n in names}
    validate(values)  # a bad params file fails at start-up with the reason

    def on_set(changes):
        candidate = dict(values)
        for c in changes:
            if c.name in candidate:
                v = c.value
                if isinstance(v, float) and not math.isfinite(v):
                    return SetParametersResult(successful=False,
                                               reason=f"{c.name}: {v} is not a finite number")
                candidate[c.name] = v
        try:
            validate(candidate)
        except (ValueError, TypeError) as e:
            return SetParametersResult(successful=False, reason=str(e))
        return SetParametersResult(successful=True)

    def after_set(changes):
        for c in changes:
            if c.name in values:
                values[c.name] = c.value
        apply(dict(values))

    node.add_on_set_parameters_callback(on_set)
    node.add_post_set_parameters_callback(after_set)
    apply(dict(values))
    return values
