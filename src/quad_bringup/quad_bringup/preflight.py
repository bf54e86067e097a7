"""Checks a flight's command line and parameters before any process or run folder exists.

Each node's parameters are merged the way rcl merges them for ``ros2 run ... --ros-args``
(declared default, then each params file in order, then ``-p`` values), type-checked against
the declared parameter, range-checked against its descriptor and then given to the node's
own validation (the function the node calls at start-up and on every ``ros2 param set``),
so a flight that would fail at start-up fails here with one line and exit code 2.
"""
from __future__ import annotations

import importlib
import re
from pathlib import Path

import yaml

from quad_bringup.graph import config_file

from quad_core.contract import ESTIMATOR, PLANT, REFERENCE, loop_of_node
from quad_core.params import declared

# The plant and the reference: node name -> (package, module with PARAMS and the
# validation, validation's name). A loop's come from its registration (quad_core.contract).
NODE_PARAMS = {
    PLANT: ("quad_sim", "quad_sim.plant_node", "build_plant"),
    REFERENCE: ("quad_trajectory", "quad_trajectory.trajectory_node", "build"),
    ESTIMATOR: ("quad_estimator", "quad_estimator.estimator_node", "build"),
}
# The plant's parameters the estimator is given (its sensors' schedule and period).
ESTIMATOR_SHARES = ("control_period", "pose_period", "pose_latency")


def estimator_shares(plant: dict) -> dict:
    """The estimator's ``-p`` texts of the plant's values ``plant`` it shares."""
    from quad_bringup.launcher import rcl_text
    return {k: rcl_text(plant[k]) for k in ESTIMATOR_SHARES}


def estimator_overrides(config: str, plant: dict) -> dict:
    """A graph with the estimator: the plant's sensors on (``plant``, its ``-p`` texts, is
    changed) and the estimator's ``-p`` texts, the values it shares with that plant."""
    plant["sensors"] = "true"
    return estimator_shares(merged_values(PLANT, config, (), plant))


class PreflightError(ValueError):
    """What is wrong, in one line."""


def node_params(node: str):
    """(declared parameters, validate, package) of a node of the graph."""
    lp = loop_of_node(node)
    if lp is not None:
        return declared(lp.params), lp.law, lp.package
    package, mod_name, fn = NODE_PARAMS[node]
    mod = importlib.import_module(mod_name)
    return mod.PARAMS, getattr(mod, fn), package


def read_params_file(path, node: str) -> dict:
    """The ``ros__parameters`` a params file gives ``node`` (keys ``/**`` and the node's
    name, with or without a leading slash, as rcl matches them)."""
    p = Path(path)
    if not p.is_file():
        raise PreflightError(f"params file {path} does not exist")
    try:
        data = yaml.safe_load(p.read_text())
    except (yaml.YAMLError, OSError, UnicodeDecodeError) as e:
        first = str(e).splitlines()[0] if str(e) else type(e).__name__
        raise PreflightError(f"params file {path} is not valid YAML: {first}") from None
    if not isinstance(data, dict) or not data:
        raise PreflightError(f"params file {path} must map node names to "
                             f"'ros__parameters' (e.g. '/**: {{ros__parameters: ...}}')")
    out: dict = {}
    for key, body in data.items():
        if not isinstance(body, dict) or "ros__parameters" not in body:
            raise PreflightError(f"params file {path}: entry {key!r} has no "
                                 f"'ros__parameters'")
        params = body["ros__parameters"]
        if not isinstance(params, dict):
            raise PreflightError(f"params file {path}: {key}.ros__parameters is not a "
                                 f"mapping")
        if str(key) in ("/**", node, "/" + node) or str(key).endswith("/" + node):
            out.update(params)
    return out


def parse_value(text: str):
    """A ``-p name:=value`` value as rcl reads it (YAML)."""
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError:
        return text


def _type_name(v) -> str:
    if isinstance(v, bool):
        return "bool"
    if isinstance(v, int):
        return "integer"
    if isinstance(v, float):
        return "double"
    if isinstance(v, str):
        return "string"
    if isinstance(v, list):
        return "array"
    return type(v).__name__


def coerce(param, value, where: str):
    """``value`` as the declared parameter's type; PreflightError with the reason."""
    d = param.default
    name = f"{where}{param.name}"
    if isinstance(d, bool):
        if isinstance(value, bool):
            return value
    elif isinstance(d, int):
        if isinstance(value, int) and not isinstance(value, bool):
            value = int(value)
            _range(param, value, name)
            return value
    elif isinstance(d, float):
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            value = float(value)
            if value != value or value in (float("inf"), float("-inf")):
                raise PreflightError(f"{name}: {value} is not a finite number")
            _range(param, value, name)
            return value
    elif isinstance(d, str):
        if isinstance(value, str):
            return value
    elif isinstance(d, list):
        if isinstance(value, list) and value:
            kinds = {_type_name(x) for x in value}
            want = _type_name(d[0]) if d else None
            if kinds <= {"integer", "double"} and want == "double":
                return [float(x) for x in value]
            if len(kinds) == 1 and (want is None or kinds == {want}):
                return value
    raise PreflightError(f"{name}: expected {_type_name(d)}"
                         f"{' of ' + _type_name(d[0]) if isinstance(d, list) and d else ''}, "
                         f"got {value!r}")


def _range(param, value, name: str) -> None:
    if param.low is not None and not (param.low <= value <= param.high):
        raise PreflightError(f"{name}: {value} is outside its range "
                             f"[{param.low:g}, {param.high:g}]")


def merged_values(node: str, config: str | None, params_files=(), overrides=None) -> dict:
    """The values node ``node`` would start with; PreflightError if any is wrong."""
    params, validate, package = node_params(node)
    by_name = {p.name: p for p in params}
    values = {p.name: p.default for p in params}
    files = ([config_file(package, config)] if config else []) + [Path(f) for f in
                                                                  params_files]
    for f in files:
        for k, v in read_params_file(f, node).items():
            if k not in by_name:
                if k in ("use_sim_time",):
                    continue
                raise PreflightError(f"{f}: {node} has no parameter {k!r}")
            values[k] = coerce(by_name[k], v, f"{f}: {node}.")
    for k, text in (overrides or {}).items():
        if k not in by_name:
            raise PreflightError(f"--set {node}.{k}: {node} has no parameter {k!r} "
                                 f"(it has {', '.join(sorted(by_name))})")
        values[k] = coerce(by_name[k], parse_value(text), f"--set {node}.")
    try:
        validate(values)
    except (ValueError, TypeError) as e:
        raise PreflightError(f"{node} ({package}): {e}") from None
    return values


# A ROS 2 namespace (rcl's rules): absolute or relative tokens of letters, digits and _,
# a token not starting with a digit, no empty token, no trailing slash.
_NAMESPACE = re.compile(r"/?([A-Za-z_][A-Za-z0-9_]*)(/[A-Za-z_][A-Za-z0-9_]*)*")


def check_namespace(ns: str) -> str:
    if ns in ("", "/"):
        return ""
    if not _NAMESPACE.fullmatch(ns) or "__" in ns:
        raise PreflightError(f"--namespace {ns!r} is not a valid ROS 2 namespace "
                             f"(tokens of letters, digits and '_', separated by '/', "
                             f"not starting with a digit)")
    return ns


def check_domain_id(i: int) -> int:
    """``--domain-id``: :func:`quad_core.environment.check_domain_id` as a PreflightError."""
    from quad_core.environment import RosEnvironmentError, check_domain_id as check
    try:
        return check(i, "--domain-id")
    except RosEnvironmentError as e:
        raise PreflightError(str(e)) from None
