"""The light-source model folder: what ``fit`` writes and Blender's "Import light" reads.

Layout (see ``docs/light-source.md``)::

    MODEL_DIR/
      model.json          kind "light_source"; results: frame, spots, files, power
      light_field.npz     the reconstructed light field (reconstruction.save_light_field)
      photon_table.npz    the importance-sampling table (sampler.PhotonTable.save)
      far_field.ies       the far-field (goniometric) reduction, IES LM-63-2002
      gobos/spot_MM_NN.exr  one RGB float32 image per filter centre (eq. 6.13): intensity in
                          W/sr on the central rays through M's pixels; may be negative

Light-field frame (mm): filter plane S at z = 0, measurement plane M at z = d, light towards +z.
Gobo images: EXR column c ↔ s index c (+x, "image +u = light +X"), EXR row r ↔ t index
n_t − 1 − r (top row = largest t = +y, "image +v = light +Y"). A spot at (u_m, v_n, 0) looking
along +z sees pixel (s, t) in the direction (s − u_m, t − v_n, d): ``tan_extent`` gives the
image's extent in ω_x/ω_z and ω_y/ω_z.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ...atomic import atomic_path
from ...model import load_model, write_model
from .direct import spot_gobo
from .farfield import far_field_ies, write_ies
from .reconstruction import LightField, load_light_field, save_light_field
from .sampler import PhotonTable, build_photon_table

KIND = "light_source"


def write_exr(path: str | Path, rgb: np.ndarray) -> None:
    """Write an (H, W, 3) float32 image as a ZIP-compressed EXR, atomically."""
    import OpenEXR

    rgb = np.ascontiguousarray(np.asarray(rgb, dtype=np.float32))
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    with atomic_path(path) as tmp:
        with OpenEXR.File(header, {"RGB": rgb}) as f:
            f.write(str(tmp))


def read_exr(path: str | Path) -> np.ndarray:
    """Read the RGB channels of an EXR as (H, W, 3) float32."""
    import OpenEXR

    with OpenEXR.File(str(path)) as f:
        ch = f.channels()
        if "RGB" in ch:
            return np.asarray(ch["RGB"].pixels, dtype=np.float32)
        if "RGBA" in ch:
            return np.asarray(ch["RGBA"].pixels, dtype=np.float32)[..., :3]
        return np.stack([np.asarray(ch[c].pixels, np.float32) for c in "RGB"], axis=-1)


def gobo_to_image(intensity: np.ndarray) -> np.ndarray:
    """(n_s, n_t, 3) gobo in (s, t) order → EXR image rows (t descending) × columns (s)."""
    return np.ascontiguousarray(np.transpose(intensity, (1, 0, 2))[::-1])


def image_to_gobo(image: np.ndarray) -> np.ndarray:
    """Inverse of :func:`gobo_to_image`."""
    return np.ascontiguousarray(np.transpose(image[::-1], (1, 0, 2)))


def write_light_model(
    model_dir: str | Path,
    lf: LightField,
    *,
    capture_root: str | Path | None,
    luminaire_position_mm: tuple[float, float, float],
    luminaire_diameter_mm: float | None,
    extra_results: dict | None = None,
    photon_table: PhotonTable | None = None,
) -> dict:
    """Write the model folder of a reconstructed light field; return its ``results``."""
    model_dir = Path(model_dir)
    (model_dir / "gobos").mkdir(parents=True, exist_ok=True)
    with atomic_path(model_dir / "light_field.npz") as tmp:
        save_light_field(tmp.with_suffix(".npz"), lf)
        tmp.with_suffix(".npz").replace(tmp)
    table = photon_table or build_photon_table(lf)
    with atomic_path(model_dir / "photon_table.npz") as tmp:
        table.save(tmp.with_suffix(".npz"))
        tmp.with_suffix(".npz").replace(tmp)
    ies = far_field_ies(lf)
    with atomic_path(model_dir / "far_field.ies") as tmp:
        write_ies(tmp, ies)
    spots = []
    nu, nv = lf.grid.shape
    for m in range(nu):
        for n in range(nv):
            g = spot_gobo(lf, m, n)
            intensity = np.asarray(g["intensity"], dtype=np.float64)
            if intensity.ndim == 2:
                intensity = np.repeat(intensity[..., None], 3, axis=-1)
            name = f"gobos/spot_{m:02d}_{n:02d}.exr"
            write_exr(model_dir / name, gobo_to_image(intensity))
            power = np.atleast_1d(np.asarray(g["power"], dtype=float))
            spots.append(
                {
                    "m": m,
                    "n": n,
                    "position_mm": [float(x) for x in g["position"]],
                    "direction": [0.0, 0.0, 1.0],
                    "cone_half_angle_deg": math.degrees(float(g["cone_half_angle"])),
                    "tan_extent": [float(x) for x in g["tan_extent"]],
                    "gobo": name,
                    "power_w": (power if power.size == 3 else np.repeat(power, 3)).tolist(),
                    "mean_intensity_w_per_sr": intensity.mean(axis=(0, 1)).tolist(),
                }
            )
    total = np.atleast_1d(np.asarray(lf.total_power(), dtype=float))
    results = {
        "frame": {
            "description": "light-field frame in mm: filter plane S at z = 0, measurement "
            "plane M at z = distance_mm, light towards +z",
            "distance_mm": float(lf.distance),
            "luminaire_position_mm": [float(x) for x in luminaire_position_mm],
            # None: the capture records no diameter (a lab capture without it)
            "luminaire_diameter_mm": None
            if luminaire_diameter_mm is None or not math.isfinite(luminaire_diameter_mm)
            else float(luminaire_diameter_mm),
            "measurement_extent_mm": [float(x) for x in lf.plane.extent],
            "measurement_shape": [int(x) for x in lf.plane.shape],
        },
        "basis": lf.grid.kind,
        "views": [int(nu), int(nv)],
        "spacing_mm": [float(lf.grid.u.spacing), float(lf.grid.v.spacing)],
        "total_power_w": total.tolist(),
        "spots": spots,
        "files": {
            "light_field": "light_field.npz",
            "photon_table": "photon_table.npz",
            "ies": "far_field.ies",
        },
    }
    results.update(extra_results or {})
    write_model(
        model_dir,
        KIND,
        capture_root=capture_root,
        units={"length": "mm", "intensity": "W/sr", "irradiance": "W/m^2", "power": "W"},
        results=results,
        extra_files=["light_field.npz", "photon_table.npz", "far_field.ies"]
        + [s["gobo"] for s in spots],
    )
    return results


def read_light_model(model_dir: str | Path) -> tuple[dict, LightField]:
    """``(model.json index, light field)`` of a light-source model folder, checked."""
    from ...errors import BadInput

    index, _ = load_model(model_dir, KIND)
    path = Path(model_dir) / index["results"]["files"]["light_field"]
    try:
        lf = load_light_field(path)
    except (OSError, KeyError, ValueError) as exc:
        raise BadInput(f"{path}: not a light field written by this engine ({exc})") from None
    if not np.isfinite(lf.images).all():
        raise BadInput(f"{path}: images: non-finite values: expected finite numbers")
    return index, lf
