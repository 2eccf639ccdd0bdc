"""Build the Acquisition Lab extension zips with Blender's own extension tool.

    python tools/build_extension.py                       # every platform PyPI has wheels for
    python tools/build_extension.py --platforms linux-x64 # one platform (what the tests use)

Steps:

1. ``pip download --only-binary=:all: --no-deps`` the pinned runtime wheels (below) for each
   platform into ``wheels/``; wheels already there are not downloaded again. A platform for
   which any package publishes no wheel is left out, with a message naming the package.
2. Write the manifest: ``version`` from ``engine.__version__``, ``platforms`` and ``wheels``.
   A full run (no ``--platforms``) rewrites ``blender_manifest.toml`` itself; a run for some
   platforms writes only the staged copy, so tests never change the source tree.
3. Stage the extension in ``build/extension/`` and run Blender's extension CLI on it
   (``blender --command extension build`` when ``blender`` is on PATH, otherwise
   ``blender_ext.py`` from the ``bpy`` wheel) with ``--split-platforms``, giving
   ``dist/acquisition_lab-<version>-<platform>.zip``.
4. ``validate`` the linux-x64 zip (or the first one built) and print each zip's size.

numpy is not bundled: Blender ships it, and a second copy would shadow Blender's.
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import re
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
WHEELS = ROOT / "wheels"
DIST = ROOT / "dist"
STAGE = ROOT / "build" / "extension"
MANIFEST = "blender_manifest.toml"
EXTENSION_ID = "acquisition_lab"

# Runtime dependencies of the engine inside Blender, pinned to the versions the project tests
# with (Blender 4.2-5.0 run CPython 3.11). matplotlib's dependencies are listed because wheels
# are bundled without dependency resolution; python-dateutil 4 depends on tzdata, not six.
REQUIREMENTS: list[tuple[str, str]] = [
    ("mitsuba", "3.9.1"),
    ("drjit", "1.5.0"),
    ("OpenEXR", "3.5.3"),
    ("matplotlib", "3.11.2"),
    ("contourpy", "1.3.3"),
    ("cycler", "0.12.1"),
    ("fonttools", "4.69.1"),
    ("kiwisolver", "1.5.1"),
    ("packaging", "26.4"),
    ("pillow", "13.0.0"),
    ("pyparsing", "3.3.3"),
    ("python-dateutil", "4.0.0"),
    ("tzdata", "2026.6"),
    # Frames on many workers (docs/workers.md): dask + distributed and what they import.
    # psutil, msgpack, PyYAML, MarkupSafe and tornado are binary (one wheel per platform);
    # importlib_metadata (with zipp, lazy-importer) is dask's backport on Python < 3.12.
    ("dask", "2026.8.0"),
    ("distributed", "2026.8.0"),
    ("click", "8.5.1"),
    ("cloudpickle", "3.1.3"),
    ("fsspec", "2026.9.0"),
    ("importlib_metadata", "10.2.0"),
    ("zipp", "4.1.2"),
    ("lazy-importer", "0.1.0"),
    ("partd", "1.4.2"),
    ("locket", "1.0.0"),
    ("toolz", "1.2.0"),
    ("PyYAML", "6.0.4"),
    ("jinja2", "3.1.6"),
    ("MarkupSafe", "3.0.4"),
    ("msgpack", "1.2.4"),
    ("psutil", "7.2.2"),
    ("sortedcontainers", "2.4.0"),
    ("tblib", "3.2.2"),
    ("tornado", "6.6.2"),
    ("zict", "3.0.0"),
    # The gonio-BRDF rig (docs/gonio-brdf.md): colour-science (ColorChecker and camera
    # spectra, characterisation, ΔE) with scipy and its imports, xatlas (the texture atlas),
    # tifffile and pypng (the capture's 16-bit frames, `python -m engine hdr`).
    ("colour-science", "0.4.6"),
    ("scipy", "1.17.0"),
    ("imageio", "2.38.2"),
    ("typing_extensions", "4.16.0"),
    ("xatlas", "0.0.11"),
    ("tifffile", "2026.3.3"),
    ("pypng", "0.20220715.0"),
    # The translucency rig (docs/translucency.md): fast-simplification simplifies every preset
    # object (and a mesh file) to target_vertices — also in Blender's own Python, where the
    # staged rig is validated (Save, Simulate, Fit build the object).
    ("fast-simplification", "0.2.0"),
]
PYTHON_VERSION = "3.11"

# Blender platform -> pip --platform tags (pip does not widen manylinux_2_x tags by itself;
# macosx tags are widened to older macOS versions and universal2). Blender 4.2 needs glibc
# 2.28 and macOS 11.2, so newer wheels would not load on every supported system.
PLATFORM_TAGS: dict[str, list[str]] = {
    "linux-x64": [f"manylinux_2_{minor}_x86_64" for minor in range(28, 16, -1)]
    + ["manylinux2014_x86_64", "manylinux2010_x86_64", "manylinux1_x86_64", "linux_x86_64"],
    "windows-x64": ["win_amd64"],
    # scipy (the gonio-BRDF rig) publishes arm64 wheels for macOS 12 and later only, so on
    # Apple silicon the extension needs macOS 12 (Blender 4.2 itself runs from 11.2).
    "macos-arm64": ["macosx_12_0_arm64"],
    "macos-x64": ["macosx_11_0_x86_64"],
}

# Top-level entries never copied into the staging folder (big, or not part of the extension;
# the manifest's paths_exclude_pattern decides the rest).
STAGE_SKIP = {
    ".git",
    ".venv",
    "venv",
    "wheels",
    "dist",
    "build",
    "out",
    "demo-out",
    "tests",
    "benchmarks",
    "tools",
    ".ci",
    ".pytest_cache",
    ".ruff_cache",
    ".acqlab-cache",
}


def log(message: str) -> None:
    print(f"build_extension: {message}", flush=True)


def engine_version() -> str:
    text = (ROOT / "engine" / "__init__.py").read_text(encoding="utf-8")
    m = re.search(r'^__version__\s*=\s*"([^"]+)"', text, re.M)
    if not m:
        raise SystemExit('engine/__init__.py has no __version__ = "..." line')
    return m.group(1)


# -- Blender's extension tool ----------------------------------------------------------------


def blender_ext_script() -> Path | None:
    """blender_ext.py inside the installed ``bpy`` wheel (found without importing bpy)."""
    spec = importlib.util.find_spec("bpy")
    if spec is None or not spec.submodule_search_locations:
        return None
    for base in spec.submodule_search_locations:
        hits = sorted(Path(base).glob("*/scripts/addons_core/bl_pkg/cli/blender_ext.py"))
        if hits:
            return hits[-1]
    return None


def extension_cli() -> list[str]:
    blender = shutil.which("blender")
    if blender:
        return [blender, "--command", "extension"]
    script = blender_ext_script()
    if script is None:
        raise SystemExit(
            "neither a `blender` binary on PATH nor the `bpy` module (pip install bpy) was found: "
            "one of them is needed for Blender's extension build tool"
        )
    return [sys.executable, str(script)]


def load_blender_ext():
    """Blender's own wheel-platform mapping, so this script and the build agree on it."""
    script = blender_ext_script()
    if script is None:
        return None
    spec = importlib.util.spec_from_file_location("_acqlab_blender_ext", script)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


_BLENDER_EXT = None


def wheel_platforms(filename: str) -> list[str]:
    """Blender platforms a wheel file serves (['*'] for a pure-Python wheel)."""
    global _BLENDER_EXT
    tag = Path(filename).stem.split("-")[-1]
    if tag == "any":
        return ["*"]
    if _BLENDER_EXT is None:
        _BLENDER_EXT = load_blender_ext() or False
    out: list[str] = []
    # compressed tag sets, e.g. manylinux_2_17_x86_64.manylinux2014_x86_64
    for one in tag.split("."):
        if _BLENDER_EXT:
            many = getattr(_BLENDER_EXT, "blender_platforms_from_wheel_platform", None)
            if many is not None:  # Blender 4.3+: a list
                out += many(one)
            else:  # Blender 4.2: blender_platform_from_wheel_platform, one name
                out.append(_BLENDER_EXT.blender_platform_from_wheel_platform(one))
        else:
            out.append(one)
    return sorted(set(out))


# -- wheels ----------------------------------------------------------------------------------


def normalise(name: str) -> str:
    return re.sub(r"[-_.]+", "_", name).lower()


def python_tag_ok(filename: str) -> bool:
    parts = Path(filename).stem.split("-")
    py, abi = parts[-3], parts[-2]
    tags = py.split(".")
    if "cp311" in tags or "py3" in tags or "py311" in tags:
        return True
    # abi3 wheels built for an older CPython 3 also load on 3.11
    return abi == "abi3" and any(t.startswith("cp3") and int(t[3:] or 0) <= 11 for t in tags)


def find_wheel(name: str, version: str, platform: str) -> Path | None:
    for path in sorted(WHEELS.glob("*.whl")):
        parts = path.stem.split("-")
        if normalise(parts[0]) != normalise(name) or parts[1] != version:
            continue
        plats = wheel_platforms(path.name)
        if python_tag_ok(path.name) and ("*" in plats or platform in plats):
            return path
    return None


def pip_download(specs: list[str], platform: str) -> subprocess.CompletedProcess:
    cmd = [
        sys.executable,
        "-m",
        "pip",
        "download",
        "--disable-pip-version-check",
        "--only-binary=:all:",
        "--no-deps",
        "--python-version",
        PYTHON_VERSION,
        "--implementation",
        "cp",
        "--dest",
        str(WHEELS),
    ]
    for tag in PLATFORM_TAGS[platform]:
        cmd += ["--platform", tag]
    return subprocess.run(cmd + specs, capture_output=True, text=True)


def fetch_platform(platform: str) -> list[Path] | None:
    """The wheels for ``platform``, downloading what is missing; None if PyPI lacks one."""
    WHEELS.mkdir(exist_ok=True)
    missing = [(n, v) for n, v in REQUIREMENTS if find_wheel(n, v, platform) is None]
    if missing:
        log(f"{platform}: downloading {', '.join(f'{n}=={v}' for n, v in missing)}")
        proc = pip_download([f"{n}=={v}" for n, v in missing], platform)
        if proc.returncode != 0:
            # One call failed: find out which package has no wheel for this platform.
            for n, v in missing:
                if (
                    find_wheel(n, v, platform) is None
                    and pip_download([f"{n}=={v}"], platform).returncode
                ):
                    log(
                        f"{platform}: left out: PyPI has no {PYTHON_VERSION} wheel of {n}=={v} "
                        f"for {', '.join(PLATFORM_TAGS[platform][:2])}"
                    )
                    return None
    found = []
    for n, v in REQUIREMENTS:
        wheel = find_wheel(n, v, platform)
        if wheel is None:
            log(f"{platform}: left out: pip downloaded no usable wheel of {n}=={v}")
            return None
        found.append(wheel)
    return found


# -- manifest and staging --------------------------------------------------------------------


def toml_list(key: str, values: list[str]) -> str:
    if not values:
        return f"{key} = [\n]"
    return f"{key} = [\n" + "".join(f'    "{v}",\n' for v in values) + "]"


def manifest_text(text: str, version: str, platforms: list[str], wheels: list[str]) -> str:
    text, n_version = re.subn(
        r'^version = "[^"]*"', f'version = "{version}"', text, count=1, flags=re.M
    )
    text, n_plat = re.subn(
        r"^platforms = \[[^\]]*\]", toml_list("platforms", platforms), text, count=1, flags=re.M
    )
    text, n_wheels = re.subn(
        r"^wheels = \[[^\]]*\]", toml_list("wheels", wheels), text, count=1, flags=re.M
    )
    if not (n_version and n_plat and n_wheels):
        raise SystemExit(
            f"{MANIFEST}: expected `version = `, `platforms = [` and `wheels = [` lines"
        )
    return text


def stage_tree(manifest: str, wheels: list[Path]) -> None:
    if STAGE.exists():
        shutil.rmtree(STAGE)
    STAGE.mkdir(parents=True)
    for entry in sorted(ROOT.iterdir()):
        if entry.name in STAGE_SKIP or entry.name == MANIFEST or entry.name.endswith(".zip"):
            continue
        if entry.is_dir():
            shutil.copytree(
                entry,
                STAGE / entry.name,
                ignore=shutil.ignore_patterns("__pycache__", "*.pyc", ".*"),
            )
        elif not entry.name.startswith("."):
            shutil.copy2(entry, STAGE / entry.name)
    (STAGE / "wheels").mkdir()
    for wheel in wheels:
        target = STAGE / "wheels" / wheel.name
        try:
            os.link(wheel, target)  # same file system: no copy of 60 MB wheels
        except OSError:
            shutil.copy2(wheel, target)
    (STAGE / MANIFEST).write_text(manifest, encoding="utf-8")


def run_cli(args: list[str]) -> None:
    cmd = extension_cli() + args
    proc = subprocess.run(cmd, text=True, capture_output=True)
    out = (proc.stdout + proc.stderr).strip()
    if out:
        for line in out.splitlines():
            log(f"  {line}")
    if proc.returncode != 0:
        raise SystemExit(f"{' '.join(cmd[:3])} ... {args[0]} failed (rc {proc.returncode})")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--platforms",
        default="",
        help="comma-separated Blender platforms (default: all of " + ", ".join(PLATFORM_TAGS) + ")",
    )
    parser.add_argument(
        "--no-download", action="store_true", help="use only wheels already in wheels/"
    )
    args = parser.parse_args(argv)

    requested = [p.strip() for p in args.platforms.split(",") if p.strip()] or list(PLATFORM_TAGS)
    unknown = [p for p in requested if p not in PLATFORM_TAGS]
    if unknown:
        parser.error(
            f"unknown platform(s) {', '.join(unknown)}: expected {', '.join(PLATFORM_TAGS)}"
        )
    full_run = not args.platforms

    version = engine_version()
    platforms: list[str] = []
    wheels: dict[str, Path] = {}
    for platform in requested:
        if args.no_download:
            found = [find_wheel(n, v, platform) for n, v in REQUIREMENTS]
            if None in found:
                log(f"{platform}: left out: wheels/ lacks some wheels (run without --no-download)")
                continue
        else:
            found = fetch_platform(platform)
            if found is None:
                continue
        platforms.append(platform)
        for wheel in found:
            wheels[wheel.name] = wheel
    if not platforms:
        raise SystemExit("no platform has all its wheels: nothing to build")

    wheel_list = [f"./wheels/{name}" for name in sorted(wheels, key=str.lower)]
    source = (ROOT / MANIFEST).read_text(encoding="utf-8")
    manifest = manifest_text(source, version, platforms, wheel_list)
    if full_run and manifest != source:
        (ROOT / MANIFEST).write_text(manifest, encoding="utf-8")
        log(
            f"{MANIFEST}: version {version}, platforms {', '.join(platforms)}, "
            f"{len(wheel_list)} wheels"
        )

    stage_tree(manifest, list(wheels.values()))
    DIST.mkdir(exist_ok=True)
    zips = [DIST / f"{EXTENSION_ID}-{version}-{p.replace('-', '_')}.zip" for p in platforms]
    for old in zips:
        old.unlink(missing_ok=True)
    run_cli(["build", "--source-dir", str(STAGE), "--output-dir", str(DIST), "--split-platforms"])
    for zip_path in zips:
        if not zip_path.is_file():
            raise SystemExit(f"the build made no {zip_path}")
        with zipfile.ZipFile(zip_path) as zf:
            count = len(zf.namelist())
        log(
            f"{zip_path.relative_to(ROOT)}: {zip_path.stat().st_size / 2**20:.1f} MiB, "
            f"{count} files"
        )
    to_validate = next(
        (z for z, p in zip(zips, platforms, strict=True) if p == "linux-x64"), zips[0]
    )
    run_cli(["validate", str(to_validate)])
    return 0


if __name__ == "__main__":
    sys.exit(main())
