"""``truss-cell report``: figures and Markdown from a bag alone."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("rclpy")
pytest.importorskip("truss_assembly_interfaces.msg")

from viz_support import CELL_CONFIG_TEXT, SEPARATION_M, TASKS, write_run_bag  # noqa: E402

from truss_assembly.cli import main  # noqa: E402
from truss_assembly.report import install_overlaps, load_run, write_report  # noqa: E402

pytestmark = pytest.mark.ros


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    run = tmp_path_factory.mktemp("run")
    write_run_bag(run / "bag", cell_config_text=CELL_CONFIG_TEXT)
    return run


def _image_has_data(path, min_colours=40, min_ink=0.02):
    """PNG decodes, is not blank: many distinct colours and a share of non-white pixels."""
    import matplotlib.image as mpimg

    img = mpimg.imread(path)[..., :3]
    assert img.shape[0] > 200 and img.shape[1] > 300
    colours = np.unique((img.reshape(-1, 3) * 255).astype(np.uint8), axis=0)
    ink = np.mean(img.min(axis=2) < 0.9)
    assert len(colours) >= min_colours, (path, len(colours))
    assert ink >= min_ink, (path, ink)
    return img


def test_load_run_reads_the_bag(run_dir):
    rec = load_run(run_dir)
    assert rec.truss_name == "test_truss" and len(rec.struts) == 9
    assert rec.robot_ids == [1, 2, 3]
    assert rec.separation_limit_m == SEPARATION_M  # from the cell config in custom_data
    assert len(rec.committed) == 9 and rec.status.phase == "done"
    assert len(rec.keep_outs) == 1 and rec.keep_outs[0][1] == pytest.approx(1.5)
    assert install_overlaps(rec) == 0.0  # the synthetic run installs serially


def test_report_cli_writes_pngs_and_markdown(run_dir, capsys):
    assert main(["report", str(run_dir)]) == 0
    out = run_dir / "report"
    assert capsys.readouterr().out.strip() == str(out / "report.md")
    md = (out / "report.md").read_text()
    for name in ("trajectories", "distances", "gantt", "delta_v"):
        assert f"]({name}.png)" in md
        _image_has_data(out / f"{name}.png")
    for label in ("x (radial) [m]", "y (along-track) [m]", "z (orbit normal) [m]",
                  "inter-robot distance [m]", "t - t0 [s]", "ΔV = Σ‖Δv‖₁ [m/s]"):
        assert f"`{label}" in md, label
    # Table 5 form: SVE rows with (strut, robot) pairs in execution order
    assert "| Beam level | a | (1,1), (2,2), (3,1), (4,3), (5,2), (6,3) |" in md
    assert "|  | b | (7,1), (8,2), (9,3) |" in md
    # Table 6 form: one row per trajectory
    table6 = md.split("Table 6")[1]
    assert table6.count("| 40.0 |") == len(TASKS)
    assert "| separation limit (m) | 2 |" in md
    assert "| time with simultaneous installs (s) | 0 |" in md


def test_distance_plot_shows_the_separation_line(run_dir, tmp_path):
    """Without a separation limit the red limit line is absent: the red pixel count drops."""
    with_limit = write_report(run_dir / "bag", tmp_path / "a")
    rec_img = _image_has_data(with_limit.out_dir / "distances.png")
    write_run_bag(tmp_path / "nolimit" / "bag")  # no cell config in the bag
    without = write_report(tmp_path / "nolimit", tmp_path / "b")
    assert without.summary["separation_limit_m"] is None
    img2 = _image_has_data(without.out_dir / "distances.png")

    def red(img):
        return np.sum((img[..., 0] > 0.9) & (img[..., 1] < 0.15) & (img[..., 2] < 0.15))

    assert red(rec_img) > red(img2) + 200


def test_report_user_errors(tmp_path, capsys):
    assert main(["report", str(tmp_path / "nothing")]) == 2
    assert "not found" in capsys.readouterr().err
    (tmp_path / "d").mkdir()
    assert main(["report", str(tmp_path / "d")]) == 2
    assert main(["report", str(tmp_path / "d"), "--separation", "-1"]) == 2
