"""Fig. 6.3 (§6.3.3): the error ``E_r`` of the constant geometric term is taken over the support
of the *reconstruction* filter ``Φ_ij`` — 15 mm for Setup B's 30 mm bellq dual at 750 mm,
``w/d = 0.02`` — and the plot ``fit`` writes shows that ratio, not the acquisition filter's
(twice too high for bellq)."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from engine.progress import null_progress
from engine.rigs.light_source import bases, reconstruction, stages
from engine.rigs.light_source.reconstruction import (
    LightField,
    MeasurementPlane,
    geometric_error_curves,
    geometric_relative_error,
)
from engine.rigs.light_source.schema import SCHEMA

PLANE = MeasurementPlane.centred(750.0, (1200.0, 1200.0), (8, 8))


def _field(kind: str, width_mm: float) -> LightField:
    grid = bases.make_grid(kind, width_mm, (5, 5))
    return LightField(grid, PLANE, np.zeros((5, 5, 8, 8)))


@pytest.mark.parametrize(
    "kind, width_mm, reconstruction_mm",
    [("bellq", 30.0, 15.0), ("bellq", 20.0, 10.0), ("bspline", 49.0, 49.0)],
)
def test_curves_use_the_reconstruction_filter_width(kind, width_mm, reconstruction_mm):
    """Table 6.3: bellq 30 mm dual ↔ 15 mm basis; the B-spline is measured with the basis."""
    data = geometric_error_curves(_field(kind, width_mm))
    ratio = list(data["curves"])[0]  # the light field's own, then the thesis' 0.02
    assert ratio == pytest.approx(reconstruction_mm / 750.0, rel=1e-12)
    assert 0.02 in data["curves"]
    th = np.radians(data["theta_deg"])
    want = 100 * geometric_relative_error(th, reconstruction_mm / 750.0)
    np.testing.assert_allclose(data["curves"][ratio], want, rtol=1e-12)
    assert data["field_of_view_deg"] == pytest.approx(math.degrees(math.atan(600 / 750)))


def test_setup_b_30mm_curve_is_the_thesis_figure():
    """Fig. 6.3: Setup B, 15 mm reconstruction filter at 750 mm — below 4 % over the field of
    view (3.91 % at 38.7°); with the acquisition filter's 30 mm it would reach 7.8 %."""
    data = geometric_error_curves(_field("bellq", 30.0))
    curve = next(iter(data["curves"].values()))
    fov = data["theta_deg"] <= data["field_of_view_deg"]
    assert 3.8 < curve[fov].max() < 4.0
    wrong = 100 * geometric_relative_error(np.radians(data["theta_deg"]), 30.0 / 750.0)
    assert wrong[fov].max() > 7.5


def test_fit_plots_the_reconstruction_filter(tmp_path, monkeypatch):
    """What ``stages.fit`` hands the plot: the light field's reconstruction filter over d
    (0.02 for the 30 mm bellq rig at 750 mm); before, 0.04 (the acquisition filter)."""
    rig = {t: {k: f.default for k, f in tab.items()} for t, tab in SCHEMA.items()}
    rig["name"] = "geometric error"
    rig["filter"].update(resolution=8)
    raw = np.zeros((5, 5, 8, 8, 3))
    raw[2, 2] = 1.0
    seen = {}

    def record(path, *args, **kwargs):
        seen["curves"] = geometric_error_curves(
            kwargs.get("lf"), kwargs.get("ratios", (0.01, 0.02, 0.04))
        )["curves"]
        return path

    monkeypatch.setattr(reconstruction, "plot_geometric_error", record)
    monkeypatch.setattr(stages, "read_frames", lambda capture, rig: raw)
    monkeypatch.setattr("engine.rigs.light_source.model_io.write_light_model", lambda *a, **k: {})
    monkeypatch.setattr("engine.rigs.light_source.plots.plot_mosaic", lambda *a, **k: None)
    capture = SimpleNamespace(
        rig=rig, rig_root=tmp_path, root=tmp_path, frames=[], index={"calibration": {}}
    )
    stages.fit(capture, tmp_path, null_progress(), rig)
    assert list(seen["curves"])[0] == pytest.approx(15.0 / 750.0)
