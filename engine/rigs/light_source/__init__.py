"""Light-source rig: the near-field light field of a luminaire measured through optical filters.

Thesis chapter 6 (§6.2-6.7). Light leaving the luminaire crosses the *sampling plane* ``S``
(z = 0), where a film filter ``Φ'_mn(u, v)`` sits at one position ``(m, n)`` of a regular grid,
and is recorded as irradiance ``E_mn(s, t)`` on the *measurement plane* ``M`` (z = d). The
reconstruction with the dual (biorthogonal) basis ``Φ_mn`` gives the projection ``L̃`` of the
light field into a finite basis (eq. 6.1-6.7), which is then rendered by importance-sampled
photon emission (§6.6.1), by a sum of textured spot lights (§6.6.2, eq. 6.13) or through its
far-field reduction (an IES file).

Modules (pure numpy, the engine runs inside Blender's Python):

``bases``           the piecewise quadratic basis Φ_bellq (eq. 6.8) with its finite-support dual,
                    the quadratic B-spline basis (§6.4.2) with the inverted Gram matrix, grids.
``reconstruction``  the measurement plane, the light field ``L̃`` (eq. 6.6, 6.7), radiance along
                    rays, irradiance on planes, the geometric-term error ``E_r`` (fig. 6.3).
``sampler``         photon emission from Walker/Vose alias tables (eq. 6.9, 6.10).
``direct``          the textured-spotlight approximation of direct illumination (eq. 6.13).
``farfield``        intensity ``I(θ, φ)``, its IES export, far-field irradiance.
``ies``             IES LM-63 files of every revision: reader, flux, the IES point emitter.
``synthetic``       closed-form luminaires (Lambertian disk, point source behind a pinhole) and
                    their filtered measurements, for known-answer tests.

Units everywhere: lengths in mm, irradiance in W/m², radiance in W/(m²·sr), intensity in W/sr,
power in W. The mathematics and the measured accuracy are in ``docs/light-source-math.md``.
"""

from ..contract import RigKind
from .figures import FIGURE_SPECS, scene_figures
from .ies_cli import IES_VERB
from .photos import PHOTOS_VERB
from .presets import PRESETS
from .room_cli import ROOM_VERB
from .schema import SCHEMA
from .stages import calibration, check_rig, fit, plan_frames, resize, simulate_frame
from .tm25 import TM25_VERB
from .validation import validate
from .validation_report import report

KIND = RigKind(
    name="light_source",
    schema=SCHEMA,
    doc="Near-field light field of a luminaire through basis-function filters (thesis ch. 6).",
    label="Light Source",
    check=check_rig,
    figures=scene_figures,
    figure_specs=FIGURE_SPECS,
    presets=PRESETS,
    verbs=(ROOM_VERB, TM25_VERB, IES_VERB, PHOTOS_VERB),
)

__all__ = [
    "KIND",
    "plan_frames",
    "calibration",
    "simulate_frame",
    "fit",
    "validate",
    "report",
    "resize",
]
