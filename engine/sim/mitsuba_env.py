"""Choosing and loading a Mitsuba variant. The only module of the engine that imports mitsuba.

Why probes in subprocesses: with Debian's LLVM 15 the first ``llvm_ad_*`` render *aborts the
process* ("LLVM ERROR: Cannot select ... X86ISD::FMAX") — no ``try`` can catch it. So each
candidate variant renders a tiny scene in a child process first; the verdicts are cached per
machine (keyed by Python, Mitsuba, Dr.Jit, the LLVM library and GPU presence).

Order (``auto``): ``cuda_ad_*`` when a GPU exists, ``llvm_ad_*``, then ``scalar_*``.
``ACQLAB_MITSUBA_VARIANT`` (a full variant name or auto/llvm/scalar/cuda) or the caller's
``requested`` overrides.
"""

from __future__ import annotations

import glob
import hashlib
import json
import os
import platform
import re
import shutil
import subprocess
import sys
import warnings
from dataclasses import asdict, dataclass, field
from importlib import metadata
from pathlib import Path

REQUEST_CHOICES = ("auto", "llvm", "scalar", "cuda")
_PROBE_SCRIPT = r"""
import sys
import mitsuba as mi
mi.set_variant(sys.argv[1])
scene = mi.load_dict({
    "type": "scene",
    "integrator": {"type": "direct"},
    "sensor": {"type": "perspective", "fov": 40,
               "film": {"type": "hdrfilm", "width": 8, "height": 8}},
    "emitter": {"type": "constant"},
    "shape": {"type": "sphere", "to_world": mi.ScalarTransform4f().translate([0, 0, 3])},
})
img = mi.render(scene, spp=2)
import numpy as np
a = np.array(img)
assert a.shape == (8, 8, 3) and np.isfinite(a).all()
print("ok", mi.variant())
"""

_chosen: "VariantChoice | None" = None


@dataclass
class ProbeResult:
    variant: str
    ok: bool
    reason: str


@dataclass
class VariantChoice:
    variant: str
    reason: str
    probes: list[ProbeResult] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)

    def to_json(self) -> dict:
        return asdict(self)


def cache_dir() -> Path:
    base = os.environ.get("ACQLAB_CACHE_DIR") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.join(Path.home(), ".cache"), "acquisition_lab"
    )
    return Path(base)


def drjit_kernel_cache() -> Path:
    return Path.home() / ".drjit"


def _version(dist: str) -> str:
    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return "absent"


def llvm_libraries() -> list[tuple[int, str]]:
    """libLLVM shared libraries on this machine as (major version, path), newest first."""
    found: dict[str, int] = {}
    patterns = [
        "/usr/lib/x86_64-linux-gnu/libLLVM*.so*",
        "/usr/lib/aarch64-linux-gnu/libLLVM*.so*",
        "/usr/lib/llvm-*/lib/libLLVM*.so*",
        "/usr/lib/libLLVM*.so*",
        "/usr/local/lib/libLLVM*.so*",
        "/opt/homebrew/opt/llvm/lib/libLLVM*.dylib",
        "/usr/local/opt/llvm/lib/libLLVM*.dylib",
    ]
    for pattern in patterns:
        for path in glob.glob(pattern):
            m = re.search(r"libLLVM[-.]?(\d+)", os.path.basename(path))
            if m and os.path.isfile(path):
                real = os.path.realpath(path)
                found.setdefault(real, int(m.group(1)))
    return sorted(((v, p) for p, v in found.items()), reverse=True)


def gpu_present() -> bool:
    if os.path.exists("/dev/nvidia0") or os.path.exists("/dev/nvidiactl"):
        return True
    return shutil.which("nvidia-smi") is not None and sys.platform == "win32"


def _machine_key() -> str:
    parts = [
        platform.node(),
        platform.machine(),
        sys.version,
        _version("mitsuba"),
        _version("drjit"),
        os.environ.get("DRJIT_LIBLLVM_PATH", ""),
        repr(llvm_libraries()),
        str(gpu_present()),
    ]
    return hashlib.sha256("|".join(parts).encode()).hexdigest()[:16]


def _cache_file() -> Path:
    return cache_dir() / f"mitsuba-probes-{_machine_key()}.json"


def _read_cache() -> dict:
    try:
        return json.loads(_cache_file().read_text())
    except (OSError, ValueError):
        return {}


def _write_cache(data: dict) -> None:
    from ..atomic import write_json

    try:
        write_json(_cache_file(), data)
    except OSError:
        pass  # a read-only home is no reason to fail; we probe again next time


def probe_variant(variant: str, timeout_s: float = 120.0, env: dict | None = None) -> ProbeResult:
    """Render a tiny scene with ``variant`` in a child process; report whether it worked."""
    try:
        proc = subprocess.run(
            [sys.executable, "-c", _PROBE_SCRIPT, variant],
            capture_output=True,
            text=True,
            timeout=timeout_s,
            env=env,
        )
    except subprocess.TimeoutExpired:
        return ProbeResult(variant, False, f"probe timed out after {timeout_s:.0f} s")
    if proc.returncode == 0 and "ok" in proc.stdout:
        return ProbeResult(variant, True, "renders a test scene")
    tail = (proc.stderr or proc.stdout).strip().splitlines()
    last = next((ln for ln in reversed(tail) if "LLVM ERROR" in ln), tail[-1] if tail else "")
    if proc.returncode < 0 or proc.returncode == 134:
        why = f"the process aborted (rc {proc.returncode}): {last.strip()[:200]}"
    else:
        why = f"failed (rc {proc.returncode}): {last.strip()[:200]}"
    return ProbeResult(variant, False, why)


def _candidates(requested: str, flavour: str) -> list[str]:
    ad = f"_ad_{flavour}"
    if requested == "auto":
        order = (["cuda" + ad] if gpu_present() else []) + ["llvm" + ad, "scalar_" + flavour]
    elif requested == "cuda":
        order = ["cuda" + ad, "llvm" + ad, "scalar_" + flavour]
    elif requested == "llvm":
        order = ["llvm" + ad, "scalar_" + flavour]
    elif requested == "scalar":
        order = ["scalar_" + flavour]
    else:  # a full variant name
        order = [requested]
    return order


def in_flavour(variant: str, flavour: str) -> str:
    """``variant`` in ``flavour`` (``llvm_ad_rgb`` → ``llvm_ad_spectral``); others unchanged."""
    for other in ("_rgb", "_spectral"):
        if variant.endswith(other) and other != "_" + flavour:
            return variant[: -len(other)] + "_" + flavour
    return variant


def choose_variant(
    requested: str | None = None, flavour: str = "rgb", use_cache: bool = True
) -> VariantChoice:
    """Pick a usable Mitsuba variant without ever crashing this process.

    ``requested``: None (use ``ACQLAB_MITSUBA_VARIANT`` or ``auto``), one of
    auto/llvm/scalar/cuda, or a full variant name such as ``scalar_spectral``.
    """
    source = "requested"
    if requested is None or requested == "auto":
        env_value = os.environ.get("ACQLAB_MITSUBA_VARIANT", "").strip()
        if env_value:  # the user's choice of device, in the flavour this caller needs
            requested, source = in_flavour(env_value, flavour), "ACQLAB_MITSUBA_VARIANT"
        else:
            requested, source = "auto", "auto"
    cache = _read_cache() if use_cache else {}
    probes: list[ProbeResult] = []
    notes: list[str] = []
    for variant in _candidates(requested, flavour):
        cached = cache.get(variant)
        if cached is not None:
            result = ProbeResult(**cached)
        else:
            result = probe_variant(variant)
            if not result.ok and variant.startswith("llvm") and "LLVM ERROR" in result.reason:
                retry = _retry_with_newer_llvm(variant)
                if retry is not None:
                    result = retry
            cache[variant] = asdict(result)
            _write_cache(cache)
        if result.ok and result.reason.startswith("DRJIT_LIBLLVM_PATH="):
            path = result.reason.split("=", 1)[1].split()[0]
            if os.environ.get("DRJIT_LIBLLVM_PATH") != path:
                notes.append(
                    f"the default libLLVM aborts Mitsuba's {variant}; using {path} instead"
                )
                os.environ["DRJIT_LIBLLVM_PATH"] = path  # before drjit is imported here
        probes.append(result)
        if result.ok:
            why = f"{source}: {variant} {result.reason}"
            if probes[:-1]:
                skipped = "; ".join(f"{p.variant}: {p.reason}" for p in probes[:-1])
                why += f" (skipped {skipped})"
                notes.append(f"Mitsuba falls back to {variant}: {skipped}")
            return VariantChoice(variant, why, probes, notes)
    detail = "; ".join(f"{p.variant}: {p.reason}" for p in probes)
    raise RuntimeError(f"no usable Mitsuba variant ({source}={requested}): {detail}")


def _retry_with_newer_llvm(variant: str) -> ProbeResult | None:
    """After an LLVM abort, try each libLLVM >= 16 explicitly via DRJIT_LIBLLVM_PATH."""
    for major, path in llvm_libraries():
        if major < 16:
            continue
        env = dict(os.environ, DRJIT_LIBLLVM_PATH=path)
        result = probe_variant(variant, env=env)
        if result.ok:
            return ProbeResult(variant, True, f"DRJIT_LIBLLVM_PATH={path} renders a test scene")
    return None


def load_mitsuba(requested: str | None = None, flavour: str = "rgb"):
    """Import mitsuba with a probed, usable variant set; returns the ``mitsuba`` module."""
    global _chosen
    # a new choice when none is made, another variant is named, or the flavour (rgb /
    # spectral) of the one chosen is not the one asked for (the gonio-BRDF rig renders
    # spectrally in a process whose other rigs render in RGB)
    if (
        _chosen is None
        or (requested not in (None, "auto") and requested != _chosen.variant)
        or (requested in (None, "auto") and not _chosen.variant.endswith("_" + flavour))
    ):
        choice = choose_variant(requested, flavour)
        for note in choice.warnings:
            warnings.warn(note, RuntimeWarning, stacklevel=2)
        _chosen = choice
    import mitsuba as mi

    if mi.variant() != _chosen.variant:
        mi.set_variant(_chosen.variant)
        threads = os.environ.get("ACQLAB_THREADS", "")
        if threads.isdigit() and int(threads) > 0:
            import drjit as dr

            dr.set_thread_count(int(threads))
    return mi


def chosen_variant() -> VariantChoice | None:
    return _chosen


def software_versions() -> dict:
    return {
        "mitsuba": _version("mitsuba"),
        "drjit": _version("drjit"),
        "variant": _chosen.variant if _chosen else None,
    }
