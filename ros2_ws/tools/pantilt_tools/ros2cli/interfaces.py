"""Message/service classes by name and a generic message <-> YAML converter (no rclpy node needed).

`rosidl_runtime_py` is not on the package registry, so this module re-implements what the ros2 command
needs from it over the generated classes' ``get_fields_and_field_types()`` and ``__slots__``:

- :func:`get_interface` resolves ``pkg/msg/Type``, ``pkg/srv/Type`` or ``pkg/Type`` to the class;
- :func:`message_to_ordereddict` / :func:`message_to_yaml` / :func:`message_to_csv` mirror
  ``rosidl_runtime_py.convert`` (field order, truncation of long arrays and strings with ``'...'``);
- :func:`set_message_fields` fills a message from a dict (what ``topic pub`` / ``service call`` parse
  from YAML) and raises :class:`InterfaceError` naming the field when the value does not fit the type.
"""

from __future__ import annotations

import array
import importlib
import math
import re
from collections import OrderedDict
from collections.abc import Mapping
from typing import Any

import numpy as np
import yaml

_BASIC_INT = {'int8', 'uint8', 'int16', 'uint16', 'int32', 'uint32', 'int64', 'uint64', 'octet', 'char',
              'byte'}
_BASIC_FLOAT = {'float', 'double', 'long double', 'float32', 'float64'}
_INT_RANGE = {
    'int8': (-2**7, 2**7 - 1), 'uint8': (0, 2**8 - 1), 'octet': (0, 255), 'byte': (0, 255),
    'char': (0, 255), 'int16': (-2**15, 2**15 - 1), 'uint16': (0, 2**16 - 1),
    'int32': (-2**31, 2**31 - 1), 'uint32': (0, 2**32 - 1), 'int64': (-2**63, 2**63 - 1),
    'uint64': (0, 2**64 - 1),
}
_NAME_RE = re.compile(r'^([A-Za-z][A-Za-z0-9_]*)/(?:(msg|srv|action)/)?([A-Za-z][A-Za-z0-9_]*)$')


class InterfaceError(ValueError):
    """An interface name that does not resolve, or a value that does not fit a message field."""


def split_type_name(type_name: str, default_kind: str = 'msg') -> tuple[str, str, str]:
    """Split ``pkg/msg/Type`` (or ``pkg/Type``) into (package, kind, name).

    Raises:
        InterfaceError: the name is not of that shape.
    """
    match = _NAME_RE.match(type_name or '')
    if not match:
        raise InterfaceError(f"The passed type '{type_name}' is invalid")
    package, kind, name = match.group(1), match.group(2) or default_kind, match.group(3)
    return package, kind, name


def full_type_name(type_name: str, default_kind: str = 'msg') -> str:
    """Return the canonical ``pkg/kind/Type`` spelling of a type name."""
    return '/'.join(split_type_name(type_name, default_kind))


def get_interface(type_name: str, default_kind: str = 'msg') -> type:
    """Import and return the generated class of ``pkg/msg/Type``, ``pkg/srv/Type`` or ``pkg/Type``.

    Raises:
        InterfaceError: the package, module or class does not exist (the ros2cli wording).
    """
    package, kind, name = split_type_name(type_name, default_kind)
    try:
        module = importlib.import_module(f'{package}.{kind}')
    except ImportError:
        raise InterfaceError(f"The passed {_kind_word(kind)} type '{type_name}' is invalid") from None
    cls = getattr(module, name, None)
    if cls is None or (not hasattr(cls, '_TYPE_SUPPORT') and not hasattr(cls, 'Request')):
        raise InterfaceError(f"The passed {_kind_word(kind)} type '{type_name}' is invalid")
    return cls


def get_message(type_name: str) -> type:
    """The message class of ``pkg/msg/Type`` (see :func:`get_interface`)."""
    return get_interface(type_name, 'msg')


def get_service(type_name: str) -> type:
    """The service class of ``pkg/srv/Type`` (see :func:`get_interface`)."""
    return get_interface(type_name, 'srv')


def type_name_of(msg_or_cls: Any) -> str:
    """``pkg/msg/Type`` of a message instance or class (from its generated module path)."""
    cls = msg_or_cls if isinstance(msg_or_cls, type) else type(msg_or_cls)
    parts = cls.__module__.split('.')
    return f'{parts[0]}/{parts[1]}/{cls.__name__}'


def _kind_word(kind: str) -> str:
    return {'msg': 'message', 'srv': 'service', 'action': 'action'}[kind]


def is_message(value: Any) -> bool:
    """True for an instance of a generated message class."""
    return hasattr(type(value), 'get_fields_and_field_types') and hasattr(value, '__slots__')


# ---------------------------------------------------------------------------------------------- to YAML

def message_to_ordereddict(msg: Any, *, truncate_length: int | None = None, no_arr: bool = False,
                           no_str: bool = False) -> OrderedDict:
    """Convert a message to an OrderedDict of plain Python values, fields in declaration order.

    Arrays and strings longer than ``truncate_length`` are cut and marked with ``'...'`` (as
    ``rosidl_runtime_py.message_to_ordereddict`` does for ``ros2 topic echo``).
    """
    result: OrderedDict = OrderedDict()
    for field in msg.get_fields_and_field_types():
        result[field] = _to_plain(getattr(msg, field), truncate_length, no_arr, no_str)
    return result


def _to_plain(value: Any, truncate_length: int | None, no_arr: bool, no_str: bool) -> Any:
    if is_message(value):
        return message_to_ordereddict(value, truncate_length=truncate_length, no_arr=no_arr,
                                      no_str=no_str)
    if isinstance(value, (bytes, bytearray)):
        value = list(value)
    if isinstance(value, (list, tuple, array.array, np.ndarray)):
        if no_arr:
            return f'<array type: {type(value).__name__}, length: {len(value)}>'
        items = list(value[:truncate_length] if truncate_length is not None else value)
        plain = [_to_plain(v, truncate_length, no_arr, no_str) for v in items]
        if truncate_length is not None and len(value) > truncate_length:
            plain.append('...')
        return plain
    if isinstance(value, str):
        if no_str:
            return f'<string length: {len(value)}>'
        if truncate_length is not None and len(value) > truncate_length:
            return value[:truncate_length] + '...'
        return value
    if isinstance(value, np.generic):
        return value.item()
    return value


class _Dumper(yaml.SafeDumper):
    """SafeDumper that writes OrderedDicts as plain mappings in insertion order."""


def _represent_ordereddict(dumper: yaml.SafeDumper, data: OrderedDict) -> yaml.Node:
    return dumper.represent_mapping('tag:yaml.org,2002:map', data.items())


_Dumper.add_representer(OrderedDict, _represent_ordereddict)


def to_yaml(value: Any, flow_style: bool = False) -> str:
    """Dump a plain value (dicts in order) as YAML, as ros2cli does (no width limit, unicode)."""
    return yaml.dump(value, Dumper=_Dumper, allow_unicode=True, width=2**31 - 1,
                     default_flow_style=flow_style, sort_keys=False)


def message_to_yaml(msg: Any, *, truncate_length: int | None = None, no_arr: bool = False,
                    no_str: bool = False, flow_style: bool = False) -> str:
    """YAML text of a message (the body ``ros2 topic echo`` prints before ``---``)."""
    return to_yaml(message_to_ordereddict(msg, truncate_length=truncate_length, no_arr=no_arr,
                                          no_str=no_str), flow_style)


def message_to_csv(msg: Any, *, truncate_length: int | None = None, no_arr: bool = False,
                   no_str: bool = False) -> str:
    """One CSV line of all leaf values, depth first (``ros2 topic echo --csv``)."""
    def flatten(value: Any) -> list[str]:
        if is_message(value):
            out: list[str] = []
            for field in value.get_fields_and_field_types():
                out.extend(flatten(getattr(value, field)))
            return out
        plain = _to_plain(value, truncate_length, no_arr, no_str)
        if isinstance(plain, list):
            out = []
            for item in plain:
                out.extend(flatten(item) if is_message(item) else [str(item)])
            return out
        return [str(plain)]

    if not is_message(msg):
        return str(_to_plain(msg, truncate_length, no_arr, no_str))
    return ','.join(flatten(msg))


def get_field(msg: Any, path: str) -> Any:
    """Return the sub-field ``a.b.c`` of a message (``ros2 topic echo --field``).

    Raises:
        InterfaceError: a part of the path is not a field.
    """
    value = msg
    for part in [p for p in path.split('.') if p]:
        if not is_message(value) or part not in value.get_fields_and_field_types():
            raise InterfaceError(f"Invalid field '{path}': '{part}' is not a field of "
                                 f"{type_name_of(value) if is_message(value) else type(value).__name__}")
        value = getattr(value, part)
    return value


# -------------------------------------------------------------------------------------------- from YAML

def parse_yaml_values(text: str) -> dict:
    """Parse the YAML argument of ``topic pub`` / ``service call`` into a dict (empty text: {}).

    Raises:
        InterfaceError: not YAML, or not a mapping.
    """
    try:
        values = yaml.safe_load(text) if text and text.strip() else {}
    except yaml.YAMLError as err:
        first = str(err).splitlines()[0] if str(err) else 'parse error'
        raise InterfaceError(f'the passed value is not valid YAML: {first}') from None
    if values is None:
        values = {}
    if not isinstance(values, dict):
        raise InterfaceError('The passed value needs to be a dictionary in YAML format')
    return values


def set_message_fields(msg: Any, values: Mapping[str, Any], _prefix: str = '') -> None:
    """Fill ``msg`` in place from a mapping of field name to value (nested mappings for messages).

    Raises:
        InterfaceError: an unknown field or a value that does not fit the field's type; the message
            names the field path.
    """
    if not isinstance(values, Mapping):
        raise InterfaceError(f"field '{_prefix.rstrip('.') or '<root>'}': expected a mapping, got "
                             f"{type(values).__name__}")
    fields = msg.get_fields_and_field_types()
    for name, value in values.items():
        path = f'{_prefix}{name}'
        if name not in fields:
            raise InterfaceError(f"{type_name_of(msg)} has no field '{path}'")
        field_type = fields[name]
        current = getattr(msg, name)
        try:
            if is_message(current):
                set_message_fields(current, value if value is not None else {}, f'{path}.')
                continue
            converted = _convert(field_type, value, current, path)
            setattr(msg, name, converted)
        except InterfaceError:
            raise
        except (TypeError, ValueError, AssertionError, AttributeError) as err:
            raise InterfaceError(f"field '{path}' ({field_type}): {err}") from None


def _element_type(field_type: str) -> tuple[str, str | None]:
    """('double', 'sequence'|'array'|None) for 'sequence<double, 3>' / 'double[9]' / 'double'."""
    if field_type.startswith('sequence<'):
        inner = field_type[len('sequence<'):-1].split(',')[0].strip()
        return inner, 'sequence'
    match = re.match(r'^(.*)\[(\d+)\]$', field_type)
    if match:
        return match.group(1), 'array'
    return field_type, None


def _convert(field_type: str, value: Any, current: Any, path: str) -> Any:
    element, container = _element_type(field_type)
    if container is None:
        return _convert_scalar(element, value, path)
    if not isinstance(value, (list, tuple)):
        raise InterfaceError(f"field '{path}' ({field_type}): expected a list, got {value!r}")
    size = re.search(r'\[(\d+)\]$', field_type)
    if container == 'array' and size and len(value) != int(size.group(1)):
        raise InterfaceError(f"field '{path}' ({field_type}): expected {size.group(1)} values, "
                             f'got {len(value)}')
    bound = re.search(r',\s*(\d+)>$', field_type)
    if container == 'sequence' and bound and len(value) > int(bound.group(1)):
        raise InterfaceError(f"field '{path}' ({field_type}): at most {bound.group(1)} values, "
                             f'got {len(value)}')
    if '/' in element:  # sequence of messages
        cls = get_message(element)
        out = []
        for i, item in enumerate(value):
            sub = cls()
            set_message_fields(sub, item if item is not None else {}, f'{path}[{i}].')
            out.append(sub)
        return out
    items = [_convert_scalar(element, v, f'{path}[{i}]') for i, v in enumerate(value)]
    if isinstance(current, (bytes, bytearray)):
        return bytes(items)
    if isinstance(current, array.array):
        return array.array(current.typecode, items)
    if isinstance(current, np.ndarray):
        return np.array(items, dtype=current.dtype)
    return items


def _convert_scalar(element: str, value: Any, path: str) -> Any:
    base = element.split('<=')[0]
    if base in ('string', 'wstring'):
        if not isinstance(value, str):
            if isinstance(value, (int, float, bool)):
                return str(value)
            raise InterfaceError(f"field '{path}' ({element}): expected a string, got {value!r}")
        return value
    if base == 'boolean' or base == 'bool':
        if not isinstance(value, bool):
            raise InterfaceError(f"field '{path}' (boolean): expected true/false, got {value!r}")
        return value
    if base in _BASIC_FLOAT:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise InterfaceError(f"field '{path}' ({base}): expected a number, got {value!r}")
        return float(value)
    if base in _BASIC_INT:
        if base in ('octet', 'byte') and isinstance(value, (bytes, bytearray)) and len(value) == 1:
            return bytes(value)
        if isinstance(value, bool) or not isinstance(value, int):
            if isinstance(value, float) and math.isfinite(value) and value.is_integer():
                value = int(value)
            else:
                raise InterfaceError(f"field '{path}' ({base}): expected an integer, got {value!r}")
        low, high = _INT_RANGE[base]
        if not low <= value <= high:
            raise InterfaceError(f"field '{path}' ({base}): {value} out of range [{low}, {high}]")
        if base in ('octet', 'byte'):
            return bytes([value])
        return value
    raise InterfaceError(f"field '{path}': unsupported type {element}")
