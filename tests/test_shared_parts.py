"""The parts every rig shares: plots, report Markdown, simulator progress/cancel, units."""

from __future__ import annotations

import pytest

from engine import units
from engine.errors import Interrupted
from engine.plotting import pyplot, save_png
from engine.report_md import copy_images, fmt, grouped_warnings, percent, table
from engine.sim.runtime import check_cancel, report


def test_save_png_writes_a_png_and_closes_the_figure(tmp_path):
    plt = pyplot()
    fig, ax = plt.subplots()
    ax.plot([0, 1], [1, 0])
    out = save_png(fig, tmp_path / "a.png", dpi=50)
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert fig.number not in plt.get_fignums()


def test_save_png_leaves_the_old_file_when_drawing_fails(tmp_path):
    plt = pyplot()
    target = tmp_path / "b.png"
    target.write_bytes(b"old")
    fig, ax = plt.subplots()
    ax.text(0.5, 0.5, r"$\notacommand{$")  # mathtext fails at draw time, inside savefig
    with pytest.raises(ValueError):
        save_png(fig, target)
    assert target.read_bytes() == b"old"
    assert [p.name for p in tmp_path.iterdir()] == ["b.png"]  # no temporary file left
    assert fig.number not in plt.get_fignums()


def test_table_formats_cells_and_escapes_pipes():
    lines = table(("a", "b"), [(1.23456, "x|y"), (None, 3)])
    assert lines == ["| a | b |", "|---|---|", "| 1.23 | x\\|y |", "| — | 3 |"]
    assert fmt(0.000123456, 2) == "0.00012"
    assert percent(0.0249) == "2.49 %" and percent(None) == "—"


def test_copy_images_copies_and_links_by_name(tmp_path):
    src = tmp_path / "src"
    src.mkdir()
    (src / "p.png").write_bytes(b"png")
    dest = tmp_path / "report"
    dest.mkdir()
    assert copy_images([src / "p.png"], dest) == ["![p](p.png)"]
    assert copy_images([src / "p.png"], dest, alt="MTF") == ["![MTF](p.png)"]
    assert (dest / "p.png").read_bytes() == b"png"
    (src / "sub").mkdir()
    (src / "sub" / "p.png").write_bytes(b"other")
    with pytest.raises(ValueError, match="p.png"):
        copy_images([src / "p.png", src / "sub" / "p.png"], dest)


def test_grouped_warnings_counts_warnings_that_differ_only_in_numbers():
    out = grouped_warnings(["edge at 3.1 mm", "edge at 4.2 mm", "no plane"], unit="scans")
    assert out == ["- edge at 3.1 mm (2 scans)", "- no plane"]


def test_simulator_progress_is_clamped_and_cancel_raises():
    seen = []
    report(lambda f, m: seen.append((f, m)), 1.5, "x")
    report(None, 0.5, "ignored")
    assert seen == [(1.0, "x")]
    check_cancel(None)
    check_cancel(lambda: False)
    with pytest.raises(Interrupted, match="scan cancelled"):
        check_cancel(lambda: True, "scan")


def test_units():
    assert units.mm_to_m(750.0) == 0.75 and units.m_to_mm(0.75) == 750.0
    assert units.metres_label(3000.0) == "3 m"
    assert units.MM2_TO_M2 * units.M2_TO_MM2 == 1.0
    assert units.MM_PER_FOOT == pytest.approx(12 * units.MM_PER_INCH, rel=1e-15)


def test_capture_rig_root(tmp_path):
    from engine.capture import Capture

    cap = Capture.create_or_resume(
        tmp_path / "c", {"kind": "slanted_edge", "name": "x"}, ["f"], {}, rig_root=tmp_path
    )
    assert cap.rig_root == tmp_path
    cap.index["rig_root"] = None
    assert str(cap.rig_root) == "."
