"""The translucency rig's report section and its images: the relit model against the
path-traced truth per held-out light (difference images), the best-fit dipole's fall-off."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .validation import LIGHTS

TITLES = {"shadow_edge": "shadow edge (fig. 7.14)", "back_light": "back light (fig. 7.13)"}
DIFF_RANGE = 0.3  # ± fraction of the truth's bright level shown by the difference panels


def _view(calib: dict, ld: np.ndarray, name: str, px: int):
    """A camera at the calibrated view that faces the light (shadow edge) or looks against it
    (back light: the glow through the object), with ``px`` pixels across."""
    from ...camera import look_at_camera
    from ..gonio_brdf.poses import camera_from_json, focal_px

    cams = [camera_from_json(c) for c in calib["cameras"]]
    pos = np.array([c.position for c in cams])
    dirs = pos / np.linalg.norm(pos, axis=1, keepdims=True)
    score = dirs @ ld
    cam = cams[int(np.argmax(score) if name == "shadow_edge" else np.argmin(score))]
    fov = cam.fov_x_deg
    down = (
        np.array([0.0, 0.0, -1.0]) if abs(dirs[0] @ [0, 0, 1]) < 0.999 else np.array([0, -1.0, 0])
    )
    return look_at_camera(cam.position, np.zeros(3), down, px, px, focal_px(px, fov))


def _render(setup, cam, b: np.ndarray) -> np.ndarray:
    from . import capture as cap
    from .stages import SIM_FRESNEL

    view = cap.render_laser_images(
        setup.geo, None, b, [cam], None, [1.0], np.random.default_rng(0),
        eta=setup.base.eta, fresnel=SIM_FRESNEL, registration=False,
    )[0]  # fmt: skip
    return np.where(view["valid"], view["hdr"], np.nan)


def difference_images(setup, calib: dict, radiosity: dict, fields: dict, vt: dict, out: Path):
    """One PNG per held-out light in ``out``: truth, model, dipole and the two differences
    (seen from a calibrated camera position). Returns ``{light: file name}``."""
    from ...plotting import pyplot, save_png

    plt = pyplot()
    names = {}
    for name in LIGHTS:
        cam = _view(calib, fields[name]["direction"], name, vt["image_px"])
        imgs = {k: _render(setup, cam, b) for k, b in radiosity[name].items()}
        truth = imgs["truth"]
        level = float(np.nanpercentile(truth, 99.5)) if np.isfinite(truth).any() else 1.0
        level = level if level > 0 else 1.0
        fig, axes = plt.subplots(1, 5, figsize=(12.5, 2.9))
        for ax, key, title in zip(
            axes[:3],
            ("truth", "model", "dipole"),
            ("path-traced truth", "model", "dipole"),
            strict=True,
        ):
            tone = np.clip(np.nan_to_num(imgs[key], nan=1.0 * level) / level, 0, 1) ** (1 / 2.2)
            ax.imshow(tone)
            ax.set_title(title, fontsize=9)
        for ax, key in zip(axes[3:], ("model", "dipole"), strict=True):
            diff = np.mean(imgs[key] - truth, axis=-1) / level
            im = ax.imshow(diff, cmap="RdBu_r", vmin=-DIFF_RANGE, vmax=DIFF_RANGE)
            ax.set_title(f"{key} − truth", fontsize=9)
        for ax in axes:
            ax.set_xticks([])
            ax.set_yticks([])
        fig.colorbar(im, ax=axes[3:], shrink=0.8, label="of the bright level")
        fig.suptitle(TITLES[name], fontsize=10)
        fname = f"validation_{name}.png"
        save_png(fig, out / fname)
        names[name] = fname
    return names


def dipole_fit_plot(fit: dict, out: Path) -> Path:
    """The measured columns' fall-off (binned) against the best-fit dipole, per channel."""
    from ...plotting import pyplot, save_png

    plt = pyplot()
    d = fit["dipole_fit"]
    r = np.asarray(d["r_mm"], float)
    meas = np.array([[np.nan if x is None else x for x in row] for row in d["measured"]])
    dip = np.array([[np.nan if x is None else x for x in row] for row in d["dipole"]])
    fig, ax = plt.subplots(figsize=(5.0, 3.4))
    for c, (col, nm) in enumerate(
        zip(("tab:red", "tab:green", "tab:blue"), (635, 532, 476), strict=True)
    ):
        ax.plot(r, meas[:, c], "o", color=col, ms=4, label=f"measured {nm} nm")
        ax.plot(r, dip[:, c], "-", color=col, lw=1)
    ax.set_xscale("symlog", linthresh=max(float(r[1]) if len(r) > 1 else 1.0, 1e-3))
    ax.set_yscale("log")
    ax.set_xlabel("distance from the spot (mm)")
    ax.set_ylabel("radiosity per entering W (1/mm²)")
    ax.set_title("measured columns (dots) vs best-fit dipole (lines)", fontsize=9)
    ax.legend(fontsize=7)
    fig.tight_layout()
    return save_png(fig, out / "dipole_fit.png")


def write_report(capture, model_dir: Path, validation: dict, report_dir: Path) -> str:
    from ...report_md import copy_images, percent, table
    from .fitting import FIT_FILE

    rig = capture.rig
    v = validation
    fit = json.loads((Path(model_dir) / FIT_FILE).read_text(encoding="utf-8"))
    o, m = rig["object"], rig["medium"]
    extras = []
    if rig["veins"]["medium"] != "none":
        vm = rig["veins"]["medium"]
        extras.append(
            f"veins of {'a custom medium' if vm == 'custom' else vm} ({rig['veins']['coverage']:.0%})"
        )
    if rig["crack"]["enabled"]:
        extras.append(f"a crack {rig['crack']['thickness_mm']:g} mm thick")
    if m["shell_mm"] > 0:
        extras.append(f"hollow (shell {m['shell_mm']:g} mm)")
    if o["preset"] == "duck" and o["painted_beak"]:
        extras.append("painted opaque beak")
    lines = [
        f"Object `{o['preset']}` ({o['size_mm']:g} mm, {v['vertices']} vertices), medium "
        f"`{m['preset']}`{', ' + ', '.join(extras) if extras else ''}. "
        f"{v['spots_found']} of {v['spots']} laser spots found in {rig['camera']['views']} "
        f"views of {rig['camera']['width_px']}×{rig['camera']['height_px']} px, "
        f"{rig['laser']['paths_per_spot']} paths per spot and laser; median spot offset from "
        f"the beam's hit {v['spot_offset_median_mm']:.3g} mm. Vertices never seen: "
        f"{v['vertices_unseen']} ({percent(v['vertices_unseen_fraction'], 1)}); measured "
        f"entries of F: {percent(v['measured_fraction'], 1)}.",
        "",
        "Per held-out light, relative RMS of the vertex radiosity against the mean of two "
        f"path-traced truths ({v['truth_paths']} paths per channel each; their half "
        "difference is the truth's noise):",
        "",
    ]
    rows = []
    for name in LIGHTS:
        rows.append(
            (
                TITLES[name],
                percent(v["relit_rel_rms"][name], 1),
                percent(v["dipole_rel_rms"][name], 1),
                percent(v["global_only_rel_rms"][name], 1),
                percent(v["truth_noise_rel_rms"][name], 1),
                percent(v["relit_rel_rms_unlit"][name], 1),
                percent(v["dipole_rel_rms_unlit"][name], 1),
                " / ".join(f"{x:.3f}" for x in v["relit_power_ratio"][name]),
                " / ".join(f"{x:.3f}" for x in v["dipole_power_ratio"][name]),
            )
        )
    lines += table(
        (
            "light",
            "model",
            "best-fit dipole",
            "global term only",
            "truth noise",
            "model, unlit part",
            "dipole, unlit part",
            "model power / truth (R/G/B)",
            "dipole power / truth",
        ),
        rows,
    )
    d, t = v["dipole_fit"], v["true_medium"]
    lines += [
        "",
        "Best-fit homogeneous dipole (fitted to the measured columns): σ′s = "
        + " / ".join(f"{x:.3g}" for x in d["sigma_s_prime_per_mm"])
        + " mm⁻¹, σa = "
        + " / ".join(f"{x:.3g}" for x in d["sigma_a_per_mm"])
        + f" mm⁻¹ (η {d['eta']:g}); the object's "
        + ("" if v["homogeneous"] else "base ")
        + "medium: σ′s = "
        + " / ".join(f"{x:.3g}" for x in t["sigma_s_prime_per_mm"])
        + ", σa = "
        + " / ".join(f"{x:.3g}" for x in t["sigma_a_per_mm"])
        + ".",
    ]
    if "dipole_true_medium_rel_rms" in v:
        lines += [
            "",
            "The dipole of the true medium: "
            + ", ".join(
                f"{TITLES[n]} {percent(v['dipole_true_medium_rel_rms'][n], 1)}" for n in LIGHTS
            )
            + ".",
        ]
    if "simulator_vs_volpath" in v:
        c = v["simulator_vs_volpath"]
        lines += [
            "",
            f"Simulator vs Mitsuba volpath (index-matched slab of the medium, radiance "
            f"straight up): relative RMS {percent(c['rel_rms'], 2)} over the channels "
            f"(largest |z| {c['max_z']:.2f}).",
        ]
    lines.append("")
    paths = [Path(model_dir) / v["images"][n] for n in LIGHTS]
    paths.append(dipole_fit_plot(fit, Path(model_dir)))
    lines += copy_images(paths, report_dir)
    return "\n".join(lines)
