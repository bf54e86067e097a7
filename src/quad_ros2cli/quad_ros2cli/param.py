"""``ros2 param list | get | set | describe | dump | load`` through the node's
rcl_interfaces services, with ros2param's output (ros2cli: ros2param/verb/*.py,
ros2param/api/__init__.py; a params file read by rclpy's parameter_dict_from_yaml_file)."""
from __future__ import annotations

import re
import sys
from typing import TYPE_CHECKING

from quad_ros2cli.topic import LIST_SPIN_TIME, add_discovery_arguments

if TYPE_CHECKING:
    from quad_ros2cli.session import Session

NODE_TIMEOUT = 5.0
SERVICE_TIMEOUT = 5.0


def add_node_arguments(p, node_optional: bool = False) -> None:
    add_discovery_arguments(p, LIST_SPIN_TIME, listing=True)   # param list without NODE
    p.add_argument("node_name", nargs="?" if node_optional else None,
                   help="Name of the ROS node")
    p.add_argument("--include-hidden-nodes", action="store_true",
                   help="Consider hidden nodes as well")
    p.add_argument("--timeout", metavar="N", type=float, default=NODE_TIMEOUT,
                   help="Wait for N seconds until node becomes available "
                        f"(default {NODE_TIMEOUT:g} sec)")


def add_list_arguments(p) -> None:
    add_node_arguments(p, node_optional=True)
    p.add_argument("--filter", nargs=1,
                   help="Only parameters matching the regex expression will be showed. "
                        "Supports `re` regex syntax.")
    p.add_argument("--param-prefixes", nargs="+", default=[],
                   help="Only list parameters with the provided prefixes")
    p.add_argument("--param-type", action="store_true",
                   help="Print parameter types with parameter names")


def add_get_arguments(p) -> None:
    add_node_arguments(p)
    p.add_argument("name", help="Name of the parameter")
    p.add_argument("--hide-type", action="store_true", help="Hide the type information")


def add_set_arguments(p) -> None:
    add_node_arguments(p)
    p.add_argument("parameter_name", help="Name of the parameter")
    p.add_argument("value", help="Value of the parameter")


def add_dump_arguments(p) -> None:
    add_node_arguments(p)


def add_describe_arguments(p) -> None:
    add_node_arguments(p)
    p.add_argument("parameter_names", nargs="+", help="Names of the parameters")


def add_load_arguments(p) -> None:
    add_node_arguments(p)
    p.add_argument("parameter_file", help="Parameter file")
    p.add_argument("--no-use-wildcard", action="store_true",
                   help="Do not load parameters in the '/**' namespace into the node")


# -- helpers ---------------------------------------------------------------------------
def absolute(node_name: str) -> str:
    return node_name if node_name.startswith("/") else "/" + node_name


def value_of(pv):
    """The Python value of an rcl_interfaces/ParameterValue (arrays as lists)."""
    from rcl_interfaces.msg import ParameterType as T
    field = {T.PARAMETER_BOOL: "bool_value", T.PARAMETER_INTEGER: "integer_value",
             T.PARAMETER_DOUBLE: "double_value", T.PARAMETER_STRING: "string_value",
             T.PARAMETER_BYTE_ARRAY: "byte_array_value",
             T.PARAMETER_BOOL_ARRAY: "bool_array_value",
             T.PARAMETER_INTEGER_ARRAY: "integer_array_value",
             T.PARAMETER_DOUBLE_ARRAY: "double_array_value",
             T.PARAMETER_STRING_ARRAY: "string_array_value"}.get(pv.type)
    if field is None:
        return None
    v = getattr(pv, field)
    return v if pv.type <= T.PARAMETER_STRING else list(v)


def parse_value(text: str):
    """VALUE typed as ros2param does it (rclpy.parameter.get_parameter_value: a YAML
    scalar or list of one type); anything else is a string."""
    from rcl_interfaces.msg import ParameterType, ParameterValue
    from rclpy.parameter import get_parameter_value
    try:
        value = get_parameter_value(string_value=text)
    except Exception:  # noqa: BLE001 - rclpy's guess failed: a plain string then
        value = None
    if value is None or not isinstance(value.string_value, str):
        # e.g. a YAML mapping, which rclpy would store as a dict in string_value
        value = ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=text)
    return value


TYPE_NAMES = {1: "boolean", 2: "integer", 3: "double", 4: "string", 5: "byte array",
              6: "boolean array", 7: "integer array", 8: "double array", 9: "string array",
              0: "not set"}


def _require_node(s: Session, args):
    """The node's absolute name once it is in the graph; None if it did not appear."""
    name = absolute(args.node_name)
    if not s.wait_for_node(name, args.timeout, args.include_hidden_nodes):
        return None
    return name


def _call(s: Session, srv_type, service: str, request):
    res = s.call(srv_type, service, request, timeout=SERVICE_TIMEOUT)
    if res is None:
        raise RuntimeError("Wait for service timed out")
    return res


def list_names(s: Session, node: str, prefixes=()):
    from rcl_interfaces.srv import ListParameters
    res = _call(s, ListParameters, f"{node}/list_parameters",
                ListParameters.Request(prefixes=list(prefixes)))
    return list(res.result.names)


def get_values(s: Session, node: str, names):
    from rcl_interfaces.srv import GetParameters
    return _call(s, GetParameters, f"{node}/get_parameters",
                 GetParameters.Request(names=list(names))).values


# -- verbs -----------------------------------------------------------------------------
def list_main(args):
    from rcl_interfaces.srv import DescribeParameters
    regex = re.compile(args.filter[0]) if args.filter else None
    from quad_ros2cli.session import Session
    with Session() as s:
        if args.node_name:
            node = _require_node(s, args)
            if node is None:
                return "Node not found"
            nodes = [n for n in s.node_names(args.include_hidden_nodes) if n[2] == node]
        else:
            s.settle_graph(args.spin_time)
            nodes = s.node_names(args.include_hidden_nodes)
        names = {}
        for n in nodes:
            try:
                names[n] = list_names(s, n[2], args.param_prefixes)
            except (RuntimeError, TimeoutError) as e:
                print(f"Exception while calling service of node '{n[2]}': {e}",
                      file=sys.stderr)
        # Same order as ros2param: by (name, namespace, full name).
        for n in sorted(names):
            listed = sorted(names[n])
            if regex is not None:
                listed = [p for p in listed if regex.match(p)]
            if not args.node_name and listed:
                print(f"{n[2]}:")
            types = {}
            if args.param_type and listed:
                res = _call(s, DescribeParameters, f"{n[2]}/describe_parameters",
                            DescribeParameters.Request(names=listed))
                types = {d.name: TYPE_NAMES.get(d.type, "unknown") for d in res.descriptors}
            for p in listed:
                print(f"  {p} (type: {types[p]})" if args.param_type else f"  {p}")
    return 0


GET_LABELS = {1: ("Boolean value is:", "bool_value"), 2: ("Integer value is:", "integer_value"),
              3: ("Double value is:", "double_value"), 4: ("String value is:", "string_value"),
              5: ("Byte values are:", "byte_array_value"),
              6: ("Boolean values are:", "bool_array_value"),
              7: ("Integer values are:", "integer_array_value"),
              8: ("Double values are:", "double_array_value"),
              9: ("String values are:", "string_array_value")}


def get_main(args):
    from quad_ros2cli.session import Session
    with Session() as s:
        node = _require_node(s, args)
        if node is None:
            return "Node not found"
        values = get_values(s, node, [args.name])
    if not values:
        return "Parameter not set"
    pv = values[0]
    if pv.type == 0:
        label, value = "Parameter not set.", None
    elif pv.type in GET_LABELS:
        label, field = GET_LABELS[pv.type]
        value = getattr(pv, field)
    else:
        return f"Unknown parameter type '{pv.type}'"
    if args.hide_type:
        print(value)
    elif value is None:
        print(label)
    else:
        print(label, value)
    return 0


def set_main(args):
    from rcl_interfaces.msg import Parameter
    from rcl_interfaces.srv import SetParameters

    from quad_ros2cli.session import Session
    with Session() as s:
        node = _require_node(s, args)
        if node is None:
            return "Node not found"
        param = Parameter(name=args.parameter_name, value=parse_value(args.value))
        res = _call(s, SetParameters, f"{node}/set_parameters",
                    SetParameters.Request(parameters=[param]))
    result = res.results[0]
    if result.successful:
        print("Set parameter successful" + (": " + result.reason if result.reason else ""))
    else:
        print("Setting parameter failed" + (": " + result.reason if result.reason else ""),
              file=sys.stderr)
    return 0


def insert_nested(tree: dict, name: str, value) -> None:
    """'a.b.c' -> tree['a']['b']['c'] (rclpy's parameter separator)."""
    head, sep, rest = name.partition(".")
    if sep:
        insert_nested(tree.setdefault(head, {}), rest, value)
    else:
        tree[name] = value


def dump_main(args):
    import yaml

    from quad_ros2cli.session import Session
    with Session() as s:
        node = _require_node(s, args)
        if node is None:
            return "Node not found"
        names = sorted(list_names(s, node))
        values = get_values(s, node, names) if names else []
    params: dict = {}
    for name, pv in zip(names, values):
        insert_nested(params, name, value_of(pv))
    print(yaml.dump({node: {"ros__parameters": params}}, default_flow_style=False))
    return 0


def format_descriptor(d) -> str:
    """ros2param's describe text of one rcl_interfaces/ParameterDescriptor."""
    lines = [f"Parameter name: {d.name}", f"  Type: {TYPE_NAMES.get(d.type, 'unknown')}"]
    if d.description:
        lines.append(f"  Description: {d.description}")
    lines.append("  Constraints:")
    if d.read_only:
        lines.append("    Read only: true")
    ranges = list(d.floating_point_range) + list(d.integer_range)
    if ranges:
        r = ranges[0]
        lines += [f"    Min value: {r.from_value}", f"    Max value: {r.to_value}"]
        if r.step:
            lines.append(f"    Step: {r.step}")
    if d.additional_constraints:
        lines.append(f"    Additional constraints: {d.additional_constraints}")
    return "\n".join(lines) + "\n"


def describe_main(args):
    from rcl_interfaces.srv import DescribeParameters

    from quad_ros2cli.session import Session
    with Session() as s:
        node = _require_node(s, args)
        if node is None:
            return "Node not found"
        res = _call(s, DescribeParameters, f"{node}/describe_parameters",
                    DescribeParameters.Request(names=list(args.parameter_names)))
    for d in res.descriptors:
        print(format_descriptor(d), end="")
    return 0


def parameters_from_file(path: str, use_wildcard: bool) -> list:
    """The rcl_interfaces Parameters a params file gives, as rclpy's
    parameter_dict_from_yaml_file reads it for ros2param's load (every node entry of the
    file, the '/**' entry first when ``use_wildcard``); RuntimeError with the reason for a
    file that is not a parameter file."""
    import yaml
    from rclpy.parameter import parameter_dict_from_yaml_file
    try:
        with open(path) as f:
            content = yaml.safe_load(f)
    except OSError as e:
        raise RuntimeError(f"Cannot read parameter file '{path}': {e.strerror}") from None
    except yaml.YAMLError as e:
        raise RuntimeError(f"Cannot parse parameter file '{path}': {e}") from None
    if not isinstance(content, dict):
        raise RuntimeError("YAML file is not a valid ROS parameter file")
    try:
        return list(parameter_dict_from_yaml_file(path, use_wildcard).values())
    except (AttributeError, TypeError, ValueError):   # e.g. `ros__parameters:` not a mapping
        raise RuntimeError("YAML file is not a valid ROS parameter file") from None


def load_lines(parameters, results) -> list:
    """ros2param's load report: (stream, line) per parameter, in the file's order."""
    if len(results) != len(parameters):
        raise RuntimeError("Not all parameters set")
    out = []
    for p, r in zip(parameters, results):
        reason = f": {r.reason}" if r.reason else ""
        if r.successful:
            out.append((sys.stdout, f"Set parameter {p.name} successful{reason}"))
        else:
            out.append((sys.stderr, f"Set parameter {p.name} failed{reason}"))
    return out


def load_main(args):
    from rcl_interfaces.srv import SetParameters

    from quad_ros2cli.session import Session
    with Session() as s:
        node = _require_node(s, args)
        if node is None:
            return "Node not found"
        parameters = parameters_from_file(args.parameter_file, not args.no_use_wildcard)
        res = _call(s, SetParameters, f"{node}/set_parameters",
                    SetParameters.Request(parameters=parameters))
    for stream, line in load_lines(parameters, res.results):
        print(line, file=stream)
    return 0
