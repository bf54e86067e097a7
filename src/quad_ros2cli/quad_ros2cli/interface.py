"""``ros2 interface show TYPE`` with ros2interface's output (ros2cli:
ros2interface/verb/show.py; the file lookup of rosidl_runtime_py's get_interface_path);
no rclpy needed.

The .msg / .srv / .action text is printed line by line as the file has it; a field of a
message type is followed by that type's definition, indented one tab deeper. Each line is
classified as rosidl_adapter's parser classifies a one-line message (comment line, field
with a trailing comment, nested field), which rosidl_adapter itself is not imported for.
"""
from __future__ import annotations

import argparse
import os
import re
import sys
import textwrap

from quad_ros2cli.ament import package_prefix

SEPARATOR = "---"   # between request and response (and feedback) of a .srv / .action
PRIMITIVE_TYPES = ("bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16",
                   "uint16", "int32", "uint32", "int64", "uint64", "string", "wstring",
                   "duration", "time")
_UNIT = re.compile(r"(\s*\[([^,\]]+)\])")


class ReadStdinPipe(argparse.Action):
    """TYPE '-' is read from stdin (``ros2 topic type /x | ros2 interface show -``)."""

    def __call__(self, parser, namespace, values, option_string=None):
        if values == "-":
            if sys.stdin.isatty():
                parser.error("expected stdin pipe")
            values = sys.stdin.readline().strip()
        if not values:
            parser.error("the passed value is empty")
        setattr(namespace, self.dest, values)


def add_show_arguments(p) -> None:
    group = p.add_mutually_exclusive_group()
    group.add_argument("--all-comments", default=False, action="store_true",
                       help="Show all comments, including for nested interface definitions")
    group.add_argument("--no-comments", default=False, action="store_true",
                       help="Show no comments or whitespace")
    p.add_argument("type", action=ReadStdinPipe,
                   help="Show an interface definition (e.g. 'example_interfaces/msg/String'). "
                        "Passing '-' reads the argument from stdin (e.g. 'ros2 topic type "
                        "/chatter | ros2 interface show -').")


def _condense(lines: list) -> list:
    """rosidl_adapter's comment processing: a single ``[unit]`` removed, empty leading,
    trailing and repeated lines dropped, the rest dedented."""
    matches = _UNIT.findall("\n".join(lines))
    if len(matches) == 1:
        lines = [line.replace(matches[0][0], "") for line in lines]
    while lines and lines[0] == "":
        del lines[0]
    while lines and lines[-1] == "":
        del lines[-1]
    out: list = []
    for line in lines:
        if not (line == "" and out and out[-1] == ""):
            out.append(line)
    if out:
        out = textwrap.dedent("\n".join(out)).split("\n")
    return out


class InterfaceLine:
    """One line of an interface file: ``text`` as in the file (right-stripped),
    ``is_comment`` (a comment line), ``trailing_comment`` (of a field line),
    ``nested_type`` ('pkg/msg/Type' of a field of a message type)."""

    def __init__(self, pkg_name: str, text: str):
        self.text = text
        self.is_comment = False
        self.trailing_comment = None
        self.nested_type = None
        if text == SEPARATOR:
            return
        line = text.replace("\t", " ")
        if line.startswith("#"):
            self.is_comment = bool(_condense([line.lstrip("#")]))
            return
        line = line.rstrip()
        if not line:
            return
        comment = None
        index = line.find("#")
        if index >= 0:
            comment = line[index:].lstrip("#")
            line = line[:index]
            if not line.strip():          # an indented comment line
                return
            line = line.rstrip()
        type_string, _, rest = line.partition(" ")
        rest = rest.lstrip()
        if not rest:
            raise ValueError(f"Invalid field definition '{line}' in package '{pkg_name}'")
        if "=" in rest:                  # a constant
            return
        comments = _condense([comment]) if comment is not None else []
        self.trailing_comment = comments[0] if comments else None
        base = type_string
        if base.endswith("]"):
            if "[" not in base:
                raise ValueError(f"the type '{type_string}' ends with ']' but does not "
                                 "contain a '['")
            base = base[:base.rindex("[")]
        if base in PRIMITIVE_TYPES or base.startswith(("string<=", "wstring<=")):
            return
        parts = base.split("/")
        if len(parts) == 1:
            parts = [pkg_name, base]
        if len(parts) != 2 or not all(parts):
            raise ValueError(f"'{type_string}' is an invalid type name")
        self.nested_type = f"{parts[0]}/msg/{parts[1]}"


def interface_path(identifier: str) -> str:
    """rosidl_runtime_py's get_interface_path over this install's prefixes."""
    parts = identifier.split("/")
    if len(parts) < 2:
        raise ValueError(
            f"Invalid name '{identifier}'. Expected at least two parts separated by '/'")
    if not all(parts):
        raise ValueError(f"Invalid name '{identifier}'. Must not contain empty parts")
    if ".." in parts:
        raise ValueError(f"Invalid name '{identifier}'. Must not contain '..'")
    prefix = package_prefix(parts[0])
    if not prefix:
        raise LookupError(f"Unknown package '{parts[0]}'")
    path = os.path.join(prefix, "share", identifier)
    if len(parts[-1].rsplit(".", 1)) == 1:
        with_suffix = path + "." + parts[-2]
        if os.path.exists(with_suffix):
            return with_suffix
        path += ".idl"
    if not os.path.exists(path):
        raise LookupError(f"Could not find the interface '{path}'")
    return path


def interface_lines(identifier: str):
    parts = identifier.split("/")
    if len(parts) != 3:
        raise ValueError(f"Invalid name '{identifier}'. Expected three parts separated by '/'")
    with open(interface_path(identifier)) as f:
        for raw in f:
            yield InterfaceLine(parts[0], raw.rstrip())


def show_lines(identifier: str, show_comments: bool = True,
               show_nested_comments: bool = False, indent: int = 0):
    """The lines ros2interface's show prints, one at a time (nested definitions expanded
    after their field, comments of the nested ones only with ``show_nested_comments``)."""
    for line in interface_lines(identifier):
        text = line.text
        printed = True
        if not show_comments:
            if not text or line.is_comment:
                printed = False
            elif line.trailing_comment is not None:
                text = text[:text.find(line.trailing_comment) - 1].strip()
        if printed:
            yield "\t" * indent + text if text else ""
        if line.nested_type:
            yield from show_lines(line.nested_type, show_nested_comments,
                                  show_nested_comments, indent + 1)


def show_main(args):
    try:
        for text in show_lines(args.type, show_comments=args.all_comments or not
                               args.no_comments, show_nested_comments=args.all_comments):
            print(text)
    except BrokenPipeError:
        raise                    # `| head`: main() ends quietly
    except (ValueError, LookupError, OSError) as e:
        return str(e)
    return 0
