"""Description of one node process of a launch and its ``--ros-args`` command line."""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from dataclasses import KW_ONLY, dataclass
from pathlib import Path
from typing import Any

import yaml

_NAME = re.compile(r'[A-Za-z_][A-Za-z0-9_]*')
_NAMESPACE = re.compile(r'/?([A-Za-z_][A-Za-z0-9_]*)(/[A-Za-z_][A-Za-z0-9_]*)*|/')
_OUTPUTS = ('prefix', 'quiet')

ParameterSource = str | Path | Mapping[str, Any]


def _yaml_value(value: Any) -> Any:
    """Turn tuples (and nested containers) into plain YAML-able lists and dicts."""
    if isinstance(value, Mapping):
        return {str(k): _yaml_value(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_yaml_value(v) for v in value]
    return value


def parameters_yaml(parameters: Mapping[str, Any], node: str = '/**') -> str:
    """Render a parameter dict as a ROS 2 parameters file for ``node`` (default ``/**``: any node name).

    Args:
        parameters: Parameter name → value (nested mappings become dotted names, as in ROS).
        node: The node name the file is keyed by (a process holding several nodes needs their names).

    Returns:
        The YAML text.
    """
    return yaml.safe_dump({node: {'ros__parameters': _yaml_value(dict(parameters))}}, sort_keys=False)


@dataclass(frozen=True)
class Node:
    """One node to launch: a package's executable with its ROS arguments.

    Args:
        package: ROS package of the executable.
        executable: Console script name (``<prefix>/lib/<package>/<executable>``).
        name: Node name (``-r __node:=name``); also the output prefix. Default: the executable.
        namespace: Node namespace (``-r __ns:=...``), or None.
        parameters: Parameter files (str or Path) and dicts (written to a temporary YAML file at
            start), passed in order as ``--params-file`` (later ones override earlier ones).
        remappings: ``(from, to)`` pairs, passed as ``-r from:=to``.
        arguments: Plain arguments before ``--ros-args``.
        ros_arguments: Extra arguments after the others inside ``--ros-args`` (e.g. ``-p k:=v``;
            these override the parameter files).
        required: The launch ends when this node exits; its failure makes the exit code non-zero.
        respawn: Restart the node ``respawn_delay_s`` after it exits (not while shutting down).
        respawn_delay_s: Delay before a restart, s.
        env: Extra environment variables for this node only.
        output: ``'prefix'`` (lines on the launch's stdout as ``[name] line``), ``'quiet'`` (discarded)
            or ``'file:<path>'`` (appended to that file, unprefixed).

    Raises:
        ValueError: On an invalid name, namespace, output, delay or option combination.
    """

    package: str
    executable: str
    _: KW_ONLY
    name: str | None = None
    namespace: str | None = None
    parameters: Sequence[ParameterSource] = ()
    remappings: Sequence[tuple[str, str]] = ()
    arguments: Sequence[str] = ()
    ros_arguments: Sequence[str] = ()
    required: bool = False
    respawn: bool = False
    respawn_delay_s: float = 1.0
    env: Mapping[str, str] | None = None
    output: str = 'prefix'

    def __post_init__(self) -> None:
        """Validate the fields and freeze the sequences into tuples."""
        if not self.package or not self.executable:
            raise ValueError('package and executable: must be non-empty')
        if '/' in self.executable:
            raise ValueError(f'executable: {self.executable!r} must be a name, not a path')
        if self.name is not None and not _NAME.fullmatch(self.name):
            raise ValueError(f'name: {self.name!r} is not a valid ROS node name')
        if self.namespace is not None and not _NAMESPACE.fullmatch(self.namespace):
            raise ValueError(f'namespace: {self.namespace!r} is not a valid ROS namespace')
        if self.output not in _OUTPUTS and not (self.output.startswith('file:') and len(self.output) > 5):
            raise ValueError(f"output: {self.output!r} must be 'prefix', 'quiet' or 'file:<path>'")
        if not self.respawn_delay_s >= 0.0:
            raise ValueError(f'respawn_delay_s: {self.respawn_delay_s!r} must be >= 0')
        if self.required and self.respawn:
            raise ValueError('required and respawn: a node cannot be both (a required node ends the launch)')
        for source in self.parameters:
            if not isinstance(source, str | Path | Mapping):
                raise ValueError(f'parameters: {source!r} is neither a file path nor a dict')
        remappings = tuple((str(a), str(b)) for a, b in self.remappings)
        object.__setattr__(self, 'parameters', tuple(self.parameters))
        object.__setattr__(self, 'remappings', remappings)
        object.__setattr__(self, 'arguments', tuple(str(a) for a in self.arguments))
        object.__setattr__(self, 'ros_arguments', tuple(str(a) for a in self.ros_arguments))
        if self.env is not None:
            object.__setattr__(self, 'env', {str(k): str(v) for k, v in self.env.items()})

    @property
    def label(self) -> str:
        """The node's name in the launch: its output prefix and its key in ``Launch.processes()``."""
        return self.name or self.executable

    def command(self, executable_path: Path | str, parameter_files: Sequence[Path | str]) -> list[str]:
        """Build the command line.

        Args:
            executable_path: The resolved executable.
            parameter_files: One file per entry of ``parameters`` (dicts already written out).

        Returns:
            ``[exe, *arguments, '--ros-args', '-r', '__node:=name', '-r', '__ns:=ns',
            '--params-file', f, ..., '-r', 'from:=to', ..., *ros_arguments]``.
        """
        cmd = [str(executable_path), *self.arguments, '--ros-args']
        if self.name is not None:
            cmd += ['-r', f'__node:={self.name}']
        if self.namespace is not None:
            ns = self.namespace if self.namespace.startswith('/') else '/' + self.namespace
            cmd += ['-r', f'__ns:={ns}']
        for f in parameter_files:
            cmd += ['--params-file', str(f)]
        for src, dst in self.remappings:
            cmd += ['-r', f'{src}:={dst}']
        cmd += list(self.ros_arguments)
        return cmd
