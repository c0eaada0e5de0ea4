"""Strict mapping → frozen-dataclass conversion: unknown keys and ill-typed values refused with their path.

The scenario file and the parameter sections it forwards to the packages' own parameter classes
(``RigParameters``, ``CameraParameters``, ``TrackerParameters``, the controllers' parameters) all go
through :func:`build_dataclass`, so an error always names the key path (``camera.rate_hz``) and the reason,
and the validation proper stays in the classes' own ``__post_init__``.
"""

from __future__ import annotations

import dataclasses
import enum
import math
import types
import typing
from collections.abc import Mapping
from typing import Any, TypeVar

T = TypeVar('T')


class ScenarioError(ValueError):
    """A scenario (or one of its sections) that cannot be run; the message starts with the key path."""

    def __init__(self, path: str, reason: str) -> None:
        """Record the key path (dotted, may be empty) and the reason."""
        self.path = path
        self.reason = reason
        super().__init__(f'{path}: {reason}' if path else reason)


def join(path: str, key: str | int) -> str:
    """The key path of ``key`` inside ``path`` (``a.b``, ``a[0]``)."""
    if isinstance(key, int):
        return f'{path}[{key}]'
    return f'{path}.{key}' if path else str(key)


def expect_mapping(value: Any, path: str) -> Mapping[str, Any]:
    """``value`` as a mapping with string keys, or a ScenarioError at ``path``."""
    if value is None:
        return {}
    if not isinstance(value, Mapping):
        raise ScenarioError(path, f'a mapping expected, got {type(value).__name__} {value!r}')
    for key in value:
        if not isinstance(key, str):
            raise ScenarioError(path, f'keys must be strings, got {key!r}')
    return value


def refuse_unknown(value: Mapping[str, Any], allowed: typing.Iterable[str], path: str) -> None:
    """Raise a ScenarioError naming the first key of ``value`` not in ``allowed``."""
    allowed = tuple(allowed)
    for key in value:
        if key not in allowed:
            raise ScenarioError(join(path, key), f'unknown key (allowed: {", ".join(sorted(allowed))})')


def coerce(value: Any, hint: Any, path: str) -> Any:
    """Convert a YAML value to the type ``hint`` names, strictly (no string → number, no bool → number).

    Args:
        value: the value as YAML loaded it.
        hint: a resolved type hint (float, int, bool, str, tuple[...], X | None, an Enum, a Literal).
        path: key path for errors.

    Returns:
        The converted value.

    Raises:
        ScenarioError: the value does not fit the hint.
    """
    origin = typing.get_origin(hint)
    args = typing.get_args(hint)
    if hint is Any or hint is object:
        return value
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        errors = []
        for option in args:
            if option is type(None):
                continue
            try:
                return coerce(value, option, path)
            except ScenarioError as exc:
                errors.append(exc.reason)
        raise ScenarioError(path, ' or '.join(errors))
    if origin is typing.Literal:
        if value not in args:
            raise ScenarioError(path, f'one of {", ".join(map(repr, args))} expected, got {value!r}')
        return value
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ScenarioError(path, f'a number expected, got {value!r}')
        return float(value)
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ScenarioError(path, f'an integer expected, got {value!r}')
        if isinstance(value, float) and not (math.isfinite(value) and value.is_integer()):
            raise ScenarioError(path, f'an integer expected, got {value!r}')
        return int(value)
    if hint is bool:
        if not isinstance(value, bool):
            raise ScenarioError(path, f'true or false expected, got {value!r}')
        return value
    if hint is str:
        if not isinstance(value, str):
            raise ScenarioError(path, f'a string expected, got {value!r}')
        return value
    if isinstance(hint, type) and issubclass(hint, enum.Enum):
        for member in hint:
            if value in (member.value, member.name):
                return member
        raise ScenarioError(path, f'one of {", ".join(str(m.value) for m in hint)} expected, got {value!r}')
    if origin is tuple:
        if not isinstance(value, list | tuple):
            raise ScenarioError(path, f'a list expected, got {value!r}')
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(coerce(v, args[0], join(path, i)) for i, v in enumerate(value))
        if args and len(value) != len(args):
            raise ScenarioError(path, f'a list of {len(args)} values expected, got {len(value)}')
        if not args:
            return tuple(value)
        return tuple(coerce(v, a, join(path, i)) for i, (v, a) in enumerate(zip(value, args)))
    if origin is list:
        if not isinstance(value, list | tuple):
            raise ScenarioError(path, f'a list expected, got {value!r}')
        return [coerce(v, args[0], join(path, i)) if args else v for i, v in enumerate(value)]
    if dataclasses.is_dataclass(hint) and isinstance(hint, type):
        return build_dataclass(hint, value, path)
    if origin is not None and isinstance(origin, type) and issubclass(origin, Mapping):
        return dict(expect_mapping(value, path))
    return value


def field_hints(cls: type) -> dict[str, Any]:
    """The resolved type hints of the init fields of dataclass ``cls``."""
    hints = typing.get_type_hints(cls)
    return {f.name: hints.get(f.name, Any) for f in dataclasses.fields(cls) if f.init}


def build_dataclass(cls: type[T], value: Any, path: str, base: T | None = None) -> T:
    """Build a (frozen) dataclass from a mapping, refusing unknown keys and invalid values with the key path.

    Args:
        cls: the dataclass.
        value: the mapping (None: all defaults).
        path: key path of the mapping, for errors.
        base: an instance whose values stand where the mapping names nothing (a preset).

    Returns:
        The instance; its ``__post_init__`` has validated it.

    Raises:
        ScenarioError: unknown key, ill-typed value, or a value the class refuses (its ValueError message is
            kept as the reason, under the key it names where it names one).
    """
    mapping = expect_mapping(value, path)
    hints = field_hints(cls)
    refuse_unknown(mapping, hints, path)
    kwargs = {key: coerce(mapping[key], hints[key], join(path, key)) for key in mapping}
    try:
        if base is not None:
            return dataclasses.replace(base, **kwargs)
        return cls(**kwargs)
    except (ValueError, TypeError) as exc:
        if isinstance(exc, ScenarioError):
            raise
        message = str(exc)
        head = message.split(':', 1)[0].strip()
        if head in hints:
            raise ScenarioError(join(path, head), message.split(':', 1)[1].strip()) from None
        raise ScenarioError(path, message) from None


def dataclass_to_plain(obj: Any) -> Any:
    """A dataclass (or nested containers of them) as plain YAML/JSON-ready values."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: dataclass_to_plain(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, enum.Enum):
        return obj.value
    if isinstance(obj, Mapping):
        return {str(k): dataclass_to_plain(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [dataclass_to_plain(v) for v in obj]
    if isinstance(obj, float) and not math.isfinite(obj):
        return str(obj)
    return obj
