"""The ``render-room`` verb: a model folder's light field in a closed room (Mitsuba), as EXR."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from ...atomic import write_json
from ...errors import BadInput
from ..contract import RigVerb


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("model", help="light-source model folder (with model.json)")
    p.add_argument("--out", required=True, help="EXR image of the room to write")
    p.add_argument("--integrator", choices=("path", "ptracer"), default="path")
    p.add_argument("--spp", type=int, default=64)
    p.add_argument("--width", type=int, default=160, help="image width (height = 3/4 of it)")
    p.add_argument("--max-depth", type=int, default=8, help="2: direct light only")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--variant", default=None, help="Mitsuba variant (a JIT one)")
    p.add_argument("--progress", choices=("auto", "bar", "json", "none"), default="none")


def render_room_file(
    model, out, integrator="path", spp=64, width=160, max_depth=8, seed=0, variant=None
) -> dict:
    """Render the room lit by ``model`` and write ``out`` (EXR) and ``out``.json (settings)."""
    from .mitsuba_emitter import render_room
    from .model_io import write_exr

    if spp < 1 or width < 4:
        raise BadInput(f"--spp = {spp}, --width = {width}: expected spp >= 1 and width >= 4")
    res = (int(width), max(3, int(width) * 3 // 4))
    img = render_room(
        str(Path(model).resolve()),
        integrator=integrator,
        max_depth=max_depth,
        resolution=res,
        spp=spp,
        seed=seed,
        variant=variant,
    )
    out = Path(out)
    write_exr(out, img.astype("float32"))
    info = {
        "model": str(model),
        "image": str(out),
        "integrator": integrator,
        "spp": spp,
        "resolution": list(res),
        "max_depth": max_depth,
        "seed": seed,
        "mean_radiance": img.mean(axis=(0, 1)).tolist(),
    }
    write_json(out.with_suffix(".json"), info)
    return info


def run(args: argparse.Namespace, progress) -> int:
    info = render_room_file(
        args.model,
        args.out,
        args.integrator,
        args.spp,
        args.width,
        args.max_depth,
        args.seed,
        args.variant,
    )
    progress.done(info)
    if progress.mode != "json":
        print(json.dumps(info, indent=2))
    return 0


ROOM_VERB = RigVerb(
    name="render-room",
    help="render a light-source model's light field in a closed room (Mitsuba, EXR)",
    description="The fitted light field as Mitsuba's 'lightfield' emitter (photons for "
    "ptracer, the eq. 6.13 spot sum for path) in a closed diffuse room with a box, the "
    "luminaire recessed in the ceiling: docs/light-source.md, 'The measured light in Mitsuba'.",
    add_arguments=add_arguments,
    run=run,
    api=render_room_file,
)
