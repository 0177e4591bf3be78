"""Text checks of the interface definitions in msg_defs/ (no ROS needed).

Every field and constant carries a comment (units and frame where physical: SI units,
LVLH frame x radial out, y along-track, z orbit normal; times in s of sim time), every
file is listed in CMakeLists.txt, and the package manifest declares what the build uses.
"""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

MSG_DEFS = Path(__file__).resolve().parents[1] / "msg_defs"
FILES = sorted(p for p in MSG_DEFS.glob("*/*") if p.suffix in (".msg", ".srv", ".action"))
FIELD = re.compile(r"^\s*([A-Za-z][\w/]*(?:\[[^\]]*\])?(?:<=\d+)?)\s+(\w+)")


def test_interface_files_exist():
    kinds = {p.parent.name for p in FILES}
    assert kinds == {"msg", "srv", "action"}, kinds


@pytest.mark.parametrize("path", FILES, ids=lambda p: f"{p.parent.name}/{p.name}")
def test_every_field_is_commented(path):
    undocumented = []
    for number, line in enumerate(path.read_text().splitlines(), 1):
        code = line.split("#", 1)[0]
        if not code.strip() or code.strip() == "---":
            continue
        assert FIELD.match(code), f"{path.name}:{number}: not a field line: {line!r}"
        if "#" not in line or not line.split("#", 1)[1].strip():
            undocumented.append(f"{path.name}:{number}: {code.strip()}")
    assert not undocumented, "fields without a comment:\n" + "\n".join(undocumented)


UNIT = re.compile(r"(?<![\w'])(m|s|m/s|m/s\^2|rad|rad/s|kg|N)(?![\w])")
UNIT_SUFFIXES = ("_s", "_m", "_mps", "_rad", "_kg", "_n")


@pytest.mark.parametrize("path", FILES, ids=lambda p: f"{p.parent.name}/{p.name}")
def test_float_fields_state_a_unit(path):
    """A float64/float32 field names its unit: a name suffix (_s, _m, _mps, ...) or a
    unit (m, s, m/s, rad, kg, N) as a word in its comment."""
    missing = []
    for line in path.read_text().splitlines():
        code, _, comment = line.partition("#")
        m = FIELD.match(code)
        if not m or not m.group(1).startswith(("float64", "float32")):
            continue
        if m.group(2).endswith(UNIT_SUFFIXES) or UNIT.search(comment):
            continue
        missing.append(line.strip())
    assert not missing, "float fields without a unit:\n" + "\n".join(missing)


def test_every_interface_file_is_built():
    text = (MSG_DEFS / "CMakeLists.txt").read_text()
    missing = [str(p.relative_to(MSG_DEFS)) for p in FILES
               if f'"{p.relative_to(MSG_DEFS)}"' not in text]
    assert not missing, f"not listed in msg_defs/CMakeLists.txt: {missing}"


def test_manifest_declares_the_build_dependencies():
    root = ET.parse(MSG_DEFS / "package.xml").getroot()
    assert root.get("format") == "3"
    assert root.findtext("name") == "truss_assembly_interfaces"
    assert root.findtext("export/build_type") == "ament_cmake"
    assert root.findtext("member_of_group") == "rosidl_interface_packages"
    deps = {e.text for e in root if e.tag in ("depend", "build_depend", "buildtool_depend")}
    cmake = (MSG_DEFS / "CMakeLists.txt").read_text()
    for pkg in re.findall(r"find_package\((\w+) REQUIRED\)", cmake):
        assert pkg in deps, f"find_package({pkg}) without a package.xml dependency"
    code = "\n".join(line.split("#", 1)[0] for p in FILES for line in p.read_text().splitlines())
    used = set(re.findall(r"\b(\w+_msgs)/\w+", code))
    for pkg in used | ({"action_msgs"} if any(p.suffix == ".action" for p in FILES) else set()):
        assert pkg in deps, f"{pkg} used by the definitions but not in package.xml"
