"""Every interface type of msg_defs/ imports, constructs with non-default values and
survives an ``rclpy.serialization`` round trip unchanged.

The list of types comes from the files in msg_defs/{msg,srv,action}, so a new .msg/.srv/
.action file is covered without touching this test (test_msg_defs.py checks that it is listed
in msg_defs/CMakeLists.txt). Values are generated from each type's rosidl slot types with a
seeded ``numpy.random.Generator``.
"""

from __future__ import annotations

import importlib
import re
import sys
import zlib
from pathlib import Path

import numpy as np
import pytest
from ros_helpers import require_ros

pytestmark = pytest.mark.ros
require_ros()  # skips this module outside the ROS venv, fails in make test

MSG_DEFS = Path(__file__).resolve().parents[1] / "msg_defs"
PKG = "truss_assembly_interfaces"


def _interface_types() -> list[tuple[str, str]]:
    """(id, dotted path) of every generated type: msgs, srv Request/Response/Event,
    action Goal/Result/Feedback and the feedback message sent on the wire."""
    out = []
    for f in sorted((MSG_DEFS / "msg").glob("*.msg")):
        out.append((f"msg/{f.stem}", f"msg.{f.stem}"))
    for f in sorted((MSG_DEFS / "srv").glob("*.srv")):
        for part in ("Request", "Response", "Event"):
            out.append((f"srv/{f.stem}.{part}", f"srv.{f.stem}.{part}"))
    for f in sorted((MSG_DEFS / "action").glob("*.action")):
        for part in ("Goal", "Result", "Feedback", "Impl.FeedbackMessage"):
            out.append((f"action/{f.stem}.{part}", f"action.{f.stem}.{part}"))
    return out


TYPES = _interface_types()


def resolve(dotted: str):
    """``"msg.Truss"`` -> the class truss_assembly_interfaces.msg.Truss."""
    kind, *names = dotted.split(".")
    obj = importlib.import_module(f"{PKG}.{kind}")
    for name in names:
        obj = getattr(obj, name)
    return obj


_INT_RANGES = {
    "int8": (-128, 127), "uint8": (0, 255), "int16": (-2**15, 2**15 - 1),
    "uint16": (0, 2**16 - 1), "int32": (-2**31, 2**31 - 1), "uint32": (0, 2**32 - 1),
    "int64": (-2**63, 2**63 - 1), "uint64": (0, 2**64 - 1),
}


def _value(slot, rng: np.random.Generator, depth: int = 0):
    """A non-default value for rosidl slot type ``slot``."""
    from rosidl_parser import definition as d

    if isinstance(slot, d.Array):
        return [_value(slot.value_type, rng, depth) for _ in range(slot.size)]
    if isinstance(slot, (d.UnboundedSequence, d.BoundedSequence)):
        n = 3 if isinstance(slot, d.UnboundedSequence) else min(3, slot.maximum_size)
        return [_value(slot.value_type, rng, depth) for _ in range(n)]
    if isinstance(slot, d.AbstractString):
        n = int(rng.integers(1, 10_000))
        text = f"v{n}-\u00b5"  # non-ASCII: CDR strings are UTF-8
        return text[: slot.maximum_size] if isinstance(slot, d.BoundedString) else text
    if isinstance(slot, d.AbstractWString):
        return f"w{int(rng.integers(1, 10_000))}-\u03b1"
    if isinstance(slot, d.NamespacedType):
        return _filled(_namespaced_class(slot.namespaces, slot.name), rng, depth + 1)
    if isinstance(slot, d.BasicType):
        t = slot.typename
        if t == "boolean":
            return True
        if t in ("double", "long double"):
            return float(rng.uniform(1.0, 1e4) * rng.choice([-1.0, 1.0]))
        if t == "float":
            return float(np.float32(rng.uniform(1.0, 1e3)))
        if t in ("octet",):
            return bytes([int(rng.integers(1, 256))])
        if t == "char":
            return "Q"
        lo, hi = _INT_RANGES[t]
        # the extremes catch width/sign errors; otherwise a random non-zero value
        choice = int(rng.integers(0, 3))
        if choice == 0:
            return hi
        if choice == 1 and lo < 0:
            return lo
        return int(rng.integers(1, min(hi, 2**31 - 1)))
    raise TypeError(f"no value generator for {slot!r}")


def _namespaced_class(namespaces, name: str):
    """The class of a rosidl NamespacedType, e.g. (geometry_msgs, msg) Point, or the
    nested action/service parts such as (pkg, action) ExecuteAssembly_Feedback, which live
    in the private module of their interface."""
    mod = importlib.import_module(".".join(namespaces))
    if hasattr(mod, name):
        return getattr(mod, name)
    for value in vars(mod).values():
        private = sys.modules.get(getattr(value, "__module__", ""))
        if private is not None and hasattr(private, name):
            return getattr(private, name)
    raise LookupError(f"{'/'.join(namespaces)}/{name} not found")


def _filled(cls, rng: np.random.Generator, depth: int = 0):
    """An instance of message class ``cls`` with every field set to a non-default value."""
    fields = list(cls.get_fields_and_field_types())
    kwargs = {name: _value(slot, rng, depth) for name, slot in zip(fields, cls.SLOT_TYPES,
                                                                   strict=True)}
    return cls(**kwargs)


def _differs(a, b) -> bool:
    if isinstance(a, (np.ndarray, list, tuple)) or type(a).__name__ == "array":
        a, b = list(a), list(b)
        return len(a) != len(b) or any(_differs(x, y) for x, y in zip(a, b, strict=True))
    return a != b


@pytest.mark.parametrize("dotted", [t[1] for t in TYPES], ids=[t[0] for t in TYPES])
def test_round_trip_with_non_default_values(dotted):
    from rclpy.serialization import deserialize_message, serialize_message

    cls = resolve(dotted)
    rng = np.random.default_rng(zlib.crc32(dotted.encode()))
    msg = _filled(cls, rng)
    default = cls()
    for name in cls.get_fields_and_field_types():
        assert _differs(getattr(msg, name), getattr(default, name)), \
            f"{dotted}.{name} still has its default value"
    data = serialize_message(msg)
    assert isinstance(data, bytes) and data != serialize_message(default)
    back = deserialize_message(data, cls)
    assert back == msg
    assert back != default
    # (bytes of a second serialization may differ: CDR alignment padding is not zeroed)


_CONSTANT = re.compile(r"^\s*(\w+)\s+([A-Z][A-Z0-9_]*)\s*=\s*([^#]+?)\s*(#.*)?$")


def _files_with_constants() -> list[Path]:
    files = sorted((MSG_DEFS / "msg").glob("*.msg")) + sorted((MSG_DEFS / "srv").glob("*.srv"))
    return [f for f in files if any(map(_CONSTANT.match, f.read_text().splitlines()))]


@pytest.mark.parametrize("path", _files_with_constants(), ids=lambda p: p.name)
def test_constants_are_generated_with_their_values(path):
    sections = path.read_text().split("\n---\n")
    parts = [f"msg.{path.stem}"] if path.suffix == ".msg" else \
        [f"srv.{path.stem}.Request", f"srv.{path.stem}.Response"]
    for dotted, section in zip(parts, sections, strict=True):
        cls = resolve(dotted)
        for m in filter(None, map(_CONSTANT.match, section.splitlines())):
            _type, name, value = m.groups()[:3]
            assert getattr(cls, name) == int(value), f"{path.name}: {name}"
