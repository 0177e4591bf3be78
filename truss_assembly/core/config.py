"""Cell configuration: one YAML file in ROS 2 ``ros__parameters`` form, read without ROS.

``config/cell.yaml`` is the single source of truth for the cell. On a ROS 2 install it is
passed to every node with ``--params-file``; the commands read the same file with
:func:`load_cell_config`. Layout::

    /**:                       # parameters every node sees
      ros__parameters:
        cell: {...}            # truss file, robot count, ...
        orbit: {...}
    sequencer:                 # parameters of one node (by node name)
      ros__parameters:
        aco: {...}

Nested mappings are ROS parameter namespaces: ``aco: {ants: 15}`` is the parameter
``aco.ants``. Lookups with :meth:`CellConfig.get` check types and name the file and the
dotted field in any error.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from truss_assembly.core.errors import UserError

_MISSING = object()


def flatten(mapping: dict, prefix: str = "") -> dict[str, Any]:
    """``{"a": {"b": 1}}`` -> ``{"a.b": 1}`` (ROS parameter naming)."""
    out: dict[str, Any] = {}
    for key, value in mapping.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            out.update(flatten(value, name + "."))
        else:
            out[name] = value
    return out


@dataclass
class CellConfig:
    """Parsed cell configuration.

    ``shared`` holds the flattened ``/**`` parameters, ``nodes[name]`` the flattened
    parameters of node ``name`` (without the shared ones).
    """

    path: Path
    shared: dict[str, Any] = field(default_factory=dict)
    nodes: dict[str, dict[str, Any]] = field(default_factory=dict)

    def params_for(self, node: str) -> dict[str, Any]:
        """All parameters node ``node`` receives: shared ones overlaid by its own."""
        merged = dict(self.shared)
        merged.update(self.nodes.get(node, {}))
        return merged

    def get(self, name: str, default: Any = _MISSING, kind: type | tuple | None = None,
            node: str | None = None) -> Any:
        """Typed lookup of dotted parameter ``name`` (node section first, then shared).

        ``kind`` float accepts ints; a float must be finite. Raises :class:`UserError`
        naming the file and field when missing (and no default) or of the wrong type.
        """
        params = self.params_for(node) if node else self.shared
        if name not in params:
            if default is _MISSING:
                where = f"{node}.ros__parameters" if node else "/**.ros__parameters"
                raise UserError(self.path, name, f"missing (expected under {where})")
            return default
        value = params[name]
        return check_type(self.path, name, value, kind) if kind else value

    def resolve(self, relative: str) -> Path:
        """A path from the config, relative to the config file's folder."""
        p = Path(relative)
        return p if p.is_absolute() else (self.path.parent / p)


def check_type(source: Any, name: str, value: Any, kind: type | tuple) -> Any:
    """Return ``value`` as ``kind`` or raise :class:`UserError` naming ``source``/``name``."""
    kinds = kind if isinstance(kind, tuple) else (kind,)
    if float in kinds and isinstance(value, int) and not isinstance(value, bool):
        value = float(value)
    if isinstance(value, bool) and bool not in kinds:
        raise UserError(source, name, f"expected {_kind_name(kinds)}, got a boolean")
    if not isinstance(value, kinds):
        raise UserError(source, name,
                        f"expected {_kind_name(kinds)}, got {type(value).__name__} {value!r}")
    if isinstance(value, float) and not math.isfinite(value):
        raise UserError(source, name, f"must be finite, got {value!r}")
    return value


def _kind_name(kinds: tuple) -> str:
    return " or ".join(k.__name__ for k in kinds)


class _Loader(yaml.SafeLoader):
    """PyYAML's safe loader reading floats as YAML 1.2 and ROS 2's parameter parser do:
    PyYAML (YAML 1.1) reads ``1e9`` and ``1.0e9`` as *strings* (its float pattern needs a
    dot and a signed exponent), while ``ros2 run --params-file`` reads them as doubles --
    the same file must mean the same to both."""


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
                    |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
                    |[-+]?\.[0-9_]+(?:[eE][-+]?[0-9]+)?
                    |[-+]?\.(?:inf|Inf|INF)
                    |\.(?:nan|NaN|NAN))$""", re.X),
    list("-+0123456789."))


def load_yaml(path: str | Path) -> Any:
    """The content of a YAML file (floats as ROS 2 reads them, :class:`_Loader`); a
    missing file or bad YAML is a :class:`UserError` naming the file and the line."""
    path = Path(path)
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise UserError(path, "file", "not found") from None
    except (IsADirectoryError, PermissionError, UnicodeDecodeError) as exc:
        raise UserError(path, "file", f"cannot be read ({exc.__class__.__name__})") from None
    return parse_yaml(text, path)


def parse_yaml(text: str, path: str | Path) -> Any:
    """YAML ``text`` parsed as :func:`load_yaml` parses a file; ``path`` names it in the
    :class:`UserError` for bad YAML."""
    try:
        return yaml.load(text, Loader=_Loader)  # noqa: S506 - a SafeLoader subclass
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}" if mark else "yaml"
        raise UserError(path, where, f"not valid YAML ({getattr(exc, 'problem', exc)})") from None


def load_cell_config(path: str | Path) -> CellConfig:
    """Read a ``ros__parameters`` YAML file; errors name the file and the problem."""
    path = Path(path)
    return cell_config_from_mapping(load_yaml(path), path)


def cell_config_from_text(text: str, path: str | Path) -> CellConfig:
    """A cell config from its YAML ``text`` (e.g. the copy a run's bag stores in its
    custom data); ``path`` names it in errors and anchors its relative paths."""
    path = Path(path)
    return cell_config_from_mapping(parse_yaml(text, path), path)


def cell_config_from_mapping(raw: Any, path: Path) -> CellConfig:
    """A :class:`CellConfig` from the parsed ``ros__parameters`` mapping of file ``path``."""
    if not isinstance(raw, dict):
        raise UserError(path, "file", "expected a mapping of node names to ros__parameters")
    cfg = CellConfig(path=path)
    for node, section in raw.items():
        if not isinstance(section, dict) or "ros__parameters" not in section:
            raise UserError(path, str(node), "expected a mapping with key 'ros__parameters'")
        params = section["ros__parameters"] or {}
        if not isinstance(params, dict):
            raise UserError(path, f"{node}.ros__parameters", "expected a mapping")
        flat = flatten(params)
        if node == "/**":
            cfg.shared = flat
        else:
            cfg.nodes[str(node).lstrip("/")] = flat
    return cfg


DEFAULT_CONFIG = Path(__file__).resolve().parents[2] / "config" / "cell.yaml"


def default_config_path() -> Path:
    """``config/cell.yaml`` of the source tree, else of the installed share folder.

    Installed layouts (colcon, ``pip install [--prefix]``) keep it in
    ``<prefix>/share/truss_assembly/config/cell.yaml``; ``<prefix>`` is found from this
    file's location (``<prefix>/lib/pythonX.Y/site-packages/truss_assembly/core``), then
    from ``AMENT_PREFIX_PATH``, then ``sys.prefix``. Falls back to the source-tree path
    (so a missing file is reported with that name).
    """
    if DEFAULT_CONFIG.exists():
        return DEFAULT_CONFIG
    import os
    import sys

    rel = Path("share") / "truss_assembly" / "config" / "cell.yaml"
    here = Path(__file__).resolve()
    prefixes = [here.parents[5]] if len(here.parents) > 5 else []
    prefixes += [Path(p) for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    prefixes.append(Path(sys.prefix))
    for prefix in prefixes:
        if (prefix / rel).is_file():
            return prefix / rel
    return DEFAULT_CONFIG
