"""Blender-only properties of the slanted-edge rig, added to ``scene.acqlab.slanted_edge``:
the target and scanner objects and the imported results (MTF figures, plots)."""

from __future__ import annotations

import math

import bpy
from bpy.props import (
    BoolProperty,
    CollectionProperty,
    FloatProperty,
    IntProperty,
    PointerProperty,
    StringProperty,
)
from bpy.types import PropertyGroup


def _figure(name: str, description: str):
    """An MTF figure of the results: NaN until imported, four decimals."""
    return FloatProperty(name=name, description=description, default=math.nan, precision=4)


class ACQLAB_PG_se_plot(PropertyGroup):
    """One plot of the analysis, loaded as an image."""

    image: PointerProperty(type=bpy.types.Image, name="Image", description="The plot's image")
    filepath: StringProperty(name="File", description="The plot's PNG file", subtype="FILE_PATH")


class ACQLAB_PG_se_results(PropertyGroup):
    """The MTF figures of the last import (from model.json's results.summary)."""

    has_results: BoolProperty(
        name="Has results", description="Results were imported", default=False
    )
    model_dir: StringProperty(
        name="Model folder", description="The imported model folder", subtype="DIR_PATH"
    )
    mtf50_cyc_per_mm: _figure(
        "MTF50 (cycles/mm)", "Frequency where the MTF falls to 0.5 (NaN: never)"
    )
    mtf10_cyc_per_mm: _figure(
        "MTF10 (cycles/mm)", "Frequency where the MTF falls to 0.1 (NaN: never)"
    )
    mtf_at_nyquist: _figure("MTF at Nyquist", "The MTF at the scanner's Nyquist frequency")
    nyquist_cyc_per_mm: _figure("Nyquist (cycles/mm)", "Half the sampling rate of the scan")
    sample_spacing_mm: _figure("Point spacing (mm)", "Mean spacing of the scan's points")
    points_used: IntProperty(
        name="Points used", description="Scan points the analysis used", default=0
    )
    scans: IntProperty(name="Scans", description="Scans in the model", default=0)
    estimator: StringProperty(name="Estimator", description="The MTF estimator used")
    plots: CollectionProperty(
        type=ACQLAB_PG_se_plot,
        name="Plots",
        description="The analysis plots (profiles, spectra, MTF, series)",
    )
    scan_objects: StringProperty(
        name="Scan objects", description="Names of the imported scan objects, comma-separated"
    )


EXTRA_PROPS = {
    "target_object": PointerProperty(
        type=bpy.types.Object,
        name="Target object",
        description="The mesh object of the slanted-edge target (made by Create Target)",
    ),
    "scanner_object": PointerProperty(
        type=bpy.types.Object,
        name="Scanner",
        description="The empty whose local frame is the scanner frame (camera at the origin "
        "looking along -z, y up, like a Blender camera)",
    ),
    "import_all_scans": BoolProperty(
        name="All scans",
        description="Import every scan of a series as a mesh, not only the first",
        default=False,
    ),
    "results": PointerProperty(
        type=ACQLAB_PG_se_results, name="Results", description="The imported MTF results"
    ),
}


PROPERTY_CLASSES = (ACQLAB_PG_se_plot, ACQLAB_PG_se_results)
