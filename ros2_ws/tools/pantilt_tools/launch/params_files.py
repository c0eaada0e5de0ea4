"""What a ROS 2 params file says to one node: its entries (its name or the wildcard), flattened."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

__all__ = ['flatten', 'node_entries', 'node_keys']


def node_keys(name: str) -> tuple[str, ...]:
    """The params-file entries that apply to node ``name``: ROS 2's wildcard and the node's name."""
    return ('/**', '**', name, f'/{name}')


def flatten(mapping: Mapping[str, Any], prefix: str = '') -> dict[str, Any]:
    """Nested parameter mappings as dotted names, as ROS reads a params file."""
    out: dict[str, Any] = {}
    for key, value in mapping.items():
        name = f'{prefix}{key}'
        if isinstance(value, Mapping):
            out.update(flatten(value, f'{name}.'))
        else:
            out[name] = value
    return out


def node_entries(document: Mapping[str, Any], name: str) -> list[dict[str, Any]]:
    """The flattened ``ros__parameters`` of each entry of ``document`` for node ``name``, in file order.

    An entry for the node without a ``ros__parameters`` mapping counts, empty (it names the node).
    """
    keys = node_keys(name)
    out = []
    for key, body in document.items():
        if str(key) in keys:
            params = body.get('ros__parameters') if isinstance(body, Mapping) else None
            out.append(flatten(params) if isinstance(params, Mapping) else {})
    return out
