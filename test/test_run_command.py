"""``truss-cell run`` (make run) before the node graph exists: it checks the config, says
what it did and what is missing, and exits 1 -- never a success it did not earn."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from truss_assembly.cli import main

REPO = Path(__file__).resolve().parents[1]


def test_run_loads_the_cell_config_and_fails_plainly(capsys):
    assert main(["run"]) == 1
    out = capsys.readouterr().out
    assert f"loaded {REPO / 'config' / 'cell.yaml'}" in out
    assert "cell 'paper_case': 3 robots" in out
    assert "crew: pyramid 3, tetrahedron 2" in out
    assert "not implemented yet" in out
    assert "node modules missing:" in out


@pytest.mark.parametrize("text, field", [
    ("/**:\n  ros__parameters:\n    cell: {name: x, truss_file: t.yaml, num_robots: 0}\n"
     "    crew: {tetrahedron: 2}\n", "cell.num_robots"),
    ("/**:\n  ros__parameters:\n    cell: {name: x, truss_file: t.yaml, num_robots: 2}\n"
     "    crew: {pyramid: 3}\n", "crew.pyramid"),
    ("/**:\n  ros__parameters:\n    cell: {name: x, num_robots: 2}\n", "cell.truss_file"),
    ("/**:\n  ros__parameters:\n    cell: {name: x, truss_file: t.yaml, num_robots: two}\n",
     "cell.num_robots"),
    ("/**: [1, 2\n", "line 2"),
])
def test_bad_config_is_one_line_and_status_2(tmp_path, capsys, text, field):
    path = tmp_path / "cell.yaml"
    path.write_text(text)
    assert main(["run", "--config", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"truss-cell: error: {path}: {field}:"), err
    assert "\n" not in err


def test_console_script_is_installed():
    exe = Path(sys.prefix, "bin", "truss-cell")
    if not exe.exists():
        pytest.skip(f"truss-cell not installed in {sys.prefix} (make install)")
    proc = subprocess.run([str(exe), "run"], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert "not implemented yet" in proc.stdout
    assert "interfaces truss_assembly_interfaces: importable" in proc.stdout
