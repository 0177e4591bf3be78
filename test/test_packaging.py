"""The install layouts ``ros2 run`` relies on, and colcon's view of the tree.

* ``pip install --prefix P .`` (a wheel build, with and without build isolation) gives
  ``P/lib/truss_assembly/<exe>`` for every node of setup.py's NODES, the ament index
  marker and ``P/share/truss_assembly/{package.xml,config,launch}``;
* colcon's ament_python build (``setup.py install``, setup.cfg's install_scripts) gives the
  same executables under its install base;
* ``colcon list --base-paths . msg_defs`` finds both packages with their build types;
* the editable install of ``make install`` made the venv an ament prefix for
  truss_assembly and put ``truss-cell`` in the venv's bin/.

Builds run on a copy of the source tree, so the work tree gets no build output.
"""

from __future__ import annotations

import ast
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PYVER = f"python{sys.version_info.major}.{sys.version_info.minor}"
IGNORED = shutil.ignore_patterns(".git", ".venv", "build", "install", "log", "runs",
                                 "__pycache__", "*.egg-info", ".pytest_cache", ".hypothesis",
                                 ".ruff_cache", ".stamps")


def setup_py_nodes() -> list[str]:
    """The NODES list of setup.py, read without running setup()."""
    tree = ast.parse((REPO / "setup.py").read_text())
    for stmt in tree.body:
        if isinstance(stmt, ast.Assign) and any(getattr(t, "id", None) == "NODES"
                                                for t in stmt.targets):
            return list(ast.literal_eval(stmt.value))
    raise AssertionError("setup.py has no NODES list")


NODES = setup_py_nodes()


def _tool(name: str) -> str:
    path = Path(sys.prefix, "bin", name)
    if path.exists():
        return str(path)
    found = shutil.which(name)
    if found is None:
        if os.environ.get("TRUSS_ASSEMBLY_REQUIRE_ROS") == "1":
            pytest.fail(f"{name} not installed in {sys.prefix}")
        pytest.skip(f"{name} not installed (run in .venv: make install)")
    return found


def _require_wheel_building_setuptools() -> None:
    """--no-build-isolation builds with this interpreter's setuptools (pinned in .venv)."""
    import importlib.util

    if importlib.util.find_spec("setuptools.command.bdist_wheel") is None:
        if os.environ.get("TRUSS_ASSEMBLY_REQUIRE_ROS") == "1":
            pytest.fail("setuptools here cannot build wheels (needs >= 70.1)")
        pytest.skip("this interpreter's setuptools cannot build wheels (use .venv)")


@pytest.fixture
def source_copy(tmp_path) -> Path:
    dst = tmp_path / "src"
    shutil.copytree(REPO, dst, ignore=IGNORED)
    return dst


def _run(argv, cwd, env=None, timeout=300) -> str:
    proc = subprocess.run(argv, cwd=cwd, env=env, capture_output=True, text=True,
                          timeout=timeout)
    assert proc.returncode == 0, f"{argv} failed:\n{proc.stdout}\n{proc.stderr}"
    return proc.stdout


def _check_launcher(path: Path, node: str) -> None:
    assert path.is_file(), f"missing executable {path}"
    assert os.access(path, os.X_OK), f"{path} is not executable"
    text = path.read_text()
    # setup.py's wheel launcher, or setuptools' entry-point script (colcon) that looks the
    # console_scripts entry up in the installed metadata (checked by the caller)
    assert f"from truss_assembly.nodes.{node} import main" in text or \
        f"'console_scripts', '{node}'" in text or f"'console_scripts','{node}'" in text, \
        f"{path} does not start truss_assembly.nodes.{node}:main:\n{text}"
    shebang = text.splitlines()[0]
    assert shebang.startswith("#!")
    interpreter = shebang[2:].strip().split()[0]
    assert Path(interpreter).exists(), f"{path}: interpreter {interpreter} does not exist"


def _check_share(prefix: Path, source: Path) -> None:
    assert (prefix / "share/ament_index/resource_index/packages/truss_assembly").is_file()
    share = prefix / "share/truss_assembly"
    assert (share / "package.xml").read_text() == (source / "package.xml").read_text()
    for cfg in sorted((source / "config").rglob("*.yaml")):
        rel = cfg.relative_to(source)
        assert (share / rel).read_text() == cfg.read_text(), f"{rel} not installed"
    for launch in sorted((source / "launch").glob("*.launch.py")):
        assert (share / "launch" / launch.name).is_file(), f"{launch.name} not installed"


def _check_truss_cell_uses_installed_config(exe: Path, prefix: Path, cwd: Path) -> None:
    """The installed truss-cell runs from that prefix and reads the prefix's config (and
    the truss file next to it): ``run --dry-run`` checks the config as a run does and names
    the file it found on its first line."""
    env = dict(os.environ, PYTHONPATH=str(prefix / "lib" / PYVER / "site-packages"))
    proc = subprocess.run([str(exe), "run", "--dry-run"], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    expected = prefix / "share/truss_assembly/config/cell.yaml"
    lines = proc.stdout.splitlines()
    assert lines[0] == f"config: {expected}", proc.stdout + proc.stderr
    assert any(line.startswith("would start: recorder, simulator") for line in lines)


@pytest.mark.parametrize("isolation", [False, True], ids=["no-build-isolation", "isolated"])
def test_pip_prefix_install_layout(source_copy, tmp_path, isolation):
    prefix = tmp_path / "P"
    # --ignore-installed: without it pip uninstalls the venv's own (editable) truss_assembly
    argv = [sys.executable, "-m", "pip", "install", "--quiet", "--no-deps",
            "--ignore-installed", "--disable-pip-version-check", "--prefix", str(prefix),
            str(source_copy)]
    if not isolation:
        _require_wheel_building_setuptools()
        argv.insert(4, "--no-build-isolation")
    _run(argv, cwd=tmp_path)
    for node in NODES:
        _check_launcher(prefix / "lib/truss_assembly" / node, node)
    assert (prefix / "bin/truss-cell").is_file()
    assert (prefix / "lib" / PYVER / "site-packages/truss_assembly/cli.py").is_file()
    _check_share(prefix, source_copy)
    _check_truss_cell_uses_installed_config(prefix / "bin/truss-cell", prefix, tmp_path)


def test_prefix_install_has_launch_files(source_copy, tmp_path):
    launch_files = sorted((REPO / "launch").glob("*.launch.py"))
    if not launch_files:
        pytest.skip("no launch/*.launch.py in the tree yet (the node graph's launch file)")
    _require_wheel_building_setuptools()
    prefix = tmp_path / "P"
    _run([sys.executable, "-m", "pip", "install", "--quiet", "--no-deps", "--ignore-installed",
          "--no-build-isolation", "--prefix", str(prefix), str(source_copy)], cwd=tmp_path)
    share = prefix / "share/truss_assembly/launch"
    # pip byte-compiles the .py data files it installs (share/.../launch/__pycache__):
    # compare the files, that cache aside
    installed = sorted(p.name for p in share.iterdir() if p.name != "__pycache__")
    assert installed == [p.name for p in launch_files]
    assert all(p.is_file() for p in share.glob("*.launch.py"))


def test_colcon_ament_python_build_layout(source_copy, tmp_path):
    """colcon's path on a ROS 2 install (setup.py install; setup.cfg's install_scripts)."""
    colcon = _tool("colcon")
    install = tmp_path / "install"
    _run([colcon, "--log-base", str(tmp_path / "log"), "build", "--base-paths", ".",
          "--build-base", str(tmp_path / "build"), "--install-base", str(install)],
         cwd=source_copy)
    prefix = install / "truss_assembly"
    for node in NODES:
        _check_launcher(prefix / "lib/truss_assembly" / node, node)
    assert not (prefix / "bin").exists(), "colcon install put executables in bin/"
    (egg_info,) = (prefix / "lib" / PYVER / "site-packages").glob("truss_assembly-*.egg-info")
    entry_points = (egg_info / "entry_points.txt").read_text()
    for node in NODES:
        assert f"{node} = truss_assembly.nodes.{node}:main" in entry_points
    _check_share(prefix, source_copy)
    assert (install / "setup.bash").is_file()
    _check_truss_cell_uses_installed_config(prefix / "lib/truss_assembly/truss-cell", prefix,
                                            tmp_path)


def test_colcon_list_finds_both_packages(tmp_path):
    colcon = _tool("colcon")
    out = _run([colcon, "--log-base", str(tmp_path / "log"), "list", "--base-paths", ".",
                "msg_defs"], cwd=REPO)
    found = {}
    for line in out.splitlines():
        name, path, build_type = line.split("\t")
        found[name] = (path, build_type)
    assert found == {
        "truss_assembly": (".", "(ros.ament_python)"),
        "truss_assembly_interfaces": ("msg_defs", "(ros.ament_cmake)"),
    }, out


def test_venv_is_an_ament_prefix_for_truss_assembly():
    """After ``make install``: editable install + data files + launchers in sys.prefix."""
    prefix = Path(sys.prefix)
    marker = prefix / "share/ament_index/resource_index/packages/truss_assembly"
    if not marker.exists():
        if os.environ.get("TRUSS_ASSEMBLY_REQUIRE_ROS") == "1":
            pytest.fail(f"truss_assembly is not installed into {prefix} (make install)")
        pytest.skip(f"truss_assembly not installed into {prefix}")
    assert (prefix / "bin/truss-cell").is_file()
    for node in NODES:
        _check_launcher(prefix / "lib/truss_assembly" / node, node)
    from ament_index_python.packages import get_package_share_directory

    share = Path(get_package_share_directory("truss_assembly"))
    assert share == prefix / "share/truss_assembly"
    assert (share / "config/cell.yaml").is_file()
    import truss_assembly

    assert Path(truss_assembly.__file__).resolve().parent == REPO / "truss_assembly", \
        "truss_assembly is not the editable install of this tree"
