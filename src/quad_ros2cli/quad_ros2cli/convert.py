"""Messages as ros2cli prints and reads them: the YAML of rosidl_runtime_py.message_to_yaml,
and its set_message_fields (a request filled from YAML).

rosidl_runtime_py is not installable here, so this reimplements its behaviour (it is not
imported): fields in the order of the message definition, nested messages as nested
mappings, arrays and sequences as lists, strings / bytes / arrays longer than
``truncate_length`` cut with a trailing '...', ``no_arr`` / ``no_str`` replace array and
string fields by a short description, numpy scalars as plain numbers, block style unless
``flow_style``.
"""
from __future__ import annotations

import array
import importlib
import sys
from collections import OrderedDict

import numpy
import yaml
from rosidl_parser import definition as idl


class _Dumper(yaml.Dumper):
    """yaml.Dumper that writes an OrderedDict as a plain mapping in its own order."""


def _represent_ordered(dumper, data):
    return yaml.nodes.MappingNode(
        "tag:yaml.org,2002:map",
        [(dumper.represent_data(k), dumper.represent_data(v)) for k, v in data.items()])


_Dumper.add_representer(OrderedDict, _represent_ordered)

_SEQUENCES = (list, tuple, array.array, numpy.ndarray)


def _type_name(t) -> str:
    if isinstance(t, idl.BasicType):
        return t.typename
    if isinstance(t, idl.AbstractString):
        return "string"
    if isinstance(t, idl.AbstractWString):
        return "wstring"
    if isinstance(t, idl.NamedType):
        return t.name
    if isinstance(t, idl.NamespacedType):
        return "/".join(t.namespaced_name())
    return "unknown"


def _array_summary(value, field_type) -> str:
    inner = _type_name(field_type.value_type)
    if isinstance(field_type, idl.Array):
        return f"<array type: {inner}[{field_type.size}]>"
    if isinstance(field_type, idl.BoundedSequence):
        return f"<sequence type: {inner}[{field_type.maximum_size}], length: {len(value)}>"
    if isinstance(field_type, idl.UnboundedSequence):
        return f"<sequence type: {inner}, length: {len(value)}>"
    return "unknown"


def message_to_ordereddict(msg, *, truncate_length=None, no_arr=False,
                           no_str=False) -> OrderedDict:
    out = OrderedDict()
    for (name, _), field_type in zip(msg.get_fields_and_field_types().items(),
                                     msg.SLOT_TYPES):
        out[name] = _value(getattr(msg, name, None), field_type, truncate_length, no_arr,
                           no_str)
    return out


def _value(v, field_type, trunc, no_arr, no_str):
    if isinstance(v, bytes):
        text = "".join(chr(c) for c in (v[:trunc] if trunc is not None else v))
        return text + "..." if trunc is not None and len(v) > trunc else text
    if isinstance(v, str):
        if no_str:
            return f"<string length: <{len(v)}>>"
        return v[:trunc] + "..." if trunc is not None and len(v) > trunc else v
    if isinstance(v, _SEQUENCES):
        if no_arr and field_type is not None:
            return _array_summary(v, field_type)
        kind = tuple if isinstance(v, tuple) else list
        cut = trunc is not None and len(v) > trunc
        items = [_value(x, None, trunc, no_arr, no_str) for x in (v[:trunc] if cut else v)]
        return kind(items + ["..."] if cut else items)
    if isinstance(v, dict):   # keys are never truncated (they could collide)
        return {_value(k, None, None, False, False): _value(x, None, trunc, no_arr, no_str)
                for k, x in v.items()}
    if isinstance(v, numpy.number):
        return v.item()
    if isinstance(v, (bool, float, int)):
        return v
    return message_to_ordereddict(v, truncate_length=trunc, no_arr=no_arr, no_str=no_str)


def message_to_yaml(msg, *, truncate_length=None, no_arr=False, no_str=False,
                    flow_style=False) -> str:
    return yaml.dump(message_to_ordereddict(msg, truncate_length=truncate_length,
                                            no_arr=no_arr, no_str=no_str),
                     Dumper=_Dumper, allow_unicode=True, width=sys.maxsize,
                     default_flow_style=flow_style)


def set_message_fields(msg, values) -> None:
    """Fill ``msg`` from a dict (the YAML of a request), as rosidl_runtime_py's
    set_message_fields does: a field takes ``type(field)(value)`` (arrays from lists,
    nested messages from dicts, sequences of messages from lists of dicts)."""
    try:
        items = values.items()
    except AttributeError:
        raise TypeError(f"Value '{values}' is expected to be a dictionary but is a "
                        f"{type(values).__name__}") from None
    slot_types = dict(zip(msg.get_fields_and_field_types(), msg.SLOT_TYPES))
    for field_name, field_value in items:
        field = getattr(msg, field_name)
        field_type = type(field)
        if field_type is array.array:
            value = field_type(field.typecode, field_value)
        elif field_type is numpy.ndarray:
            value = numpy.array(field_value, dtype=field.dtype)
        elif type(field_value) is field_type:
            value = field_value
        else:
            try:
                value = field_type(field_value)
            except TypeError:
                value = field_type()
                set_message_fields(value, field_value)
        rosidl_type = slot_types[field_name]
        if isinstance(rosidl_type, idl.AbstractNestedType) \
                and isinstance(rosidl_type.value_type, idl.NamespacedType):
            module = importlib.import_module(".".join(rosidl_type.value_type.namespaces))
            element_type = getattr(module, rosidl_type.value_type.name)
            for n in range(len(value)):
                sub = element_type()
                set_message_fields(sub, value[n])
                value[n] = sub
        setattr(msg, field_name, value)
