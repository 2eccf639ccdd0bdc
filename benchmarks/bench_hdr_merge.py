"""HDR merge: the thesis merge and our Robertson against OpenCV's, same stack, same process.

Run from the repository root (needs opencv-python-headless, a dev requirement)::

    .venv/bin/python benchmarks/bench_hdr_merge.py                 # 1500×1000, 7 exposures
    .venv/bin/python benchmarks/bench_hdr_merge.py --width 600 --height 400 --repeat 5

The stack: a smooth scene spanning 3 decades of radiance with coloured tints (known radiance
E), 7 exposures 2× apart, a camera with the sRGB transfer curve as its (non-linear) response,
shot + read noise in linear units, 8-bit codes. Timed (best of ``--repeat``; the calibrations
once each unless ``--repeat-calibration``):

- response recovery: ``cv2.createCalibrateRobertson().process`` vs our
  :func:`recover_response` (all pixels, and on a 250 000-pixel sample);
- merge with the recovered response: ``cv2.createMergeRobertson().process`` vs our
  :func:`merge_known_response`; and the thesis merge (§5.3 on device RGB, the channel-mean
  proxy of the ``hdr`` verb) with our recovered response;

each ratio is ours / OpenCV (below 1: we are faster). Errors: relative RMS and median
|relative error| against the true radiance over the pixels every method resolves, in the
units all three share (the response is 1 at code 128, OpenCV's normalisation), with no scale
fitted. OpenCV runs on ``cv2.getNumThreads()`` threads (printed); numpy on one.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from engine.rigs.gonio_brdf.hdr_cli import merge_device_rgb  # noqa: E402
from engine.rigs.gonio_brdf.robertson import merge_known_response, recover_response  # noqa: E402


def srgb_encode(v: np.ndarray) -> np.ndarray:
    return np.where(v <= 0.0031308, 12.92 * v, 1.055 * np.power(v, 1 / 2.4) - 0.055)


def srgb_decode(c: np.ndarray) -> np.ndarray:
    return np.where(c <= 0.04045, c / 12.92, np.power((c + 0.055) / 1.055, 2.4))


def make_stack(width: int, height: int, seed: int = 1):
    rng = np.random.default_rng(seed)
    y, x = np.mgrid[0:height, 0:width].astype(np.float32)
    u = np.zeros((height, width), np.float32)
    for _ in range(6):  # a smooth random field, rescaled to 3 decades
        fx, fy, ph = rng.uniform(0.5, 6, 2).tolist() + [rng.uniform(0, 2 * math.pi)]
        u += np.sin(2 * math.pi * (fx * x / width + fy * y / height) + ph).astype(np.float32)
    u = (u - u.min()) / (u.max() - u.min())
    tint = np.stack(
        [
            1 + 0.3 * np.sin(x / 97.0),
            0.8 + 0.2 * np.cos(y / 61.0),
            0.6 + 0.3 * np.sin((x + y) / 140.0),
        ],
        axis=-1,
    ).astype(np.float32)
    E = (10.0 ** (3.0 * u - 1.0))[..., None] * tint  # 0.1 .. 100 (× tint)
    times = (1.0 / 1024.0) * 2.0 ** np.arange(7)
    images = []
    for t in times:
        v = E * np.float32(t)
        sigma = np.sqrt(v / 4000.0 + 0.001**2)  # shot noise (4000 e- full well) + read noise
        v = np.clip(v + rng.standard_normal(v.shape, dtype=np.float32) * sigma, 0, 1)
        images.append(np.round(255 * srgb_encode(v)).astype(np.uint8))
    # the true radiance in the shared units: the inverse response is 1 at code 128
    x_true = E / srgb_decode(np.float32(128 / 255))
    return images, times.astype(np.float32), x_true


def best(fn, repeat: int):
    t_best, out = math.inf, None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        t_best = min(t_best, time.perf_counter() - t0)
    return t_best, out


def errors(est: np.ndarray, truth: np.ndarray, mask: np.ndarray) -> tuple[float, float]:
    rel = est[mask] / truth[mask] - 1.0
    return float(np.sqrt(np.mean(rel**2))), float(np.median(np.abs(rel)))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--width", type=int, default=1500)
    ap.add_argument("--height", type=int, default=1000)
    ap.add_argument("--repeat", type=int, default=3, help="best of N for the merges")
    ap.add_argument("--repeat-calibration", type=int, default=1)
    ap.add_argument("--cv-threads", type=int, default=None, help="cv2.setNumThreads(N)")
    args = ap.parse_args(argv)

    import cv2

    if args.cv_threads is not None:
        cv2.setNumThreads(args.cv_threads)
    images, times, x_true = make_stack(args.width, args.height)
    n_pix = args.width * args.height
    print(
        f"numpy {np.__version__}, OpenCV {cv2.__version__} ({cv2.getNumThreads()} threads); "
        f"{args.width}×{args.height} ({n_pix / 1e6:.2f} MP), 7 exposures, 8-bit, sRGB response"
    )

    # --- response recovery ---
    r = args.repeat_calibration
    t_cv_cal, cv_resp = best(lambda: cv2.createCalibrateRobertson().process(images, times), r)
    t_cal, rec = best(lambda: recover_response(images, times), r)
    t_cal_s, rec_s = best(lambda: recover_response(images, times, sample_pixels=250_000), r)
    true_inv = srgb_decode(np.arange(256) / 255.0) / srgb_decode(128 / 255.0)
    sel = slice(16, 251)

    def resp_err(inv):
        return float(np.max(np.abs(inv[sel] / true_inv[sel, None] - 1)))

    cv_inv = cv_resp.reshape(256, 3).astype(float)
    print("\nresponse recovery                 seconds  ours/OpenCV  max |rel err| codes 16..250")
    print(f"  OpenCV CalibrateRobertson      {t_cv_cal:8.3f}  {1:11.2f}  {resp_err(cv_inv):8.4f}")
    print(
        f"  ours, all pixels ({rec.iterations:2d} it.)     {t_cal:8.3f}  "
        f"{t_cal / t_cv_cal:11.3f}  {resp_err(rec.inverse_response):8.4f}"
    )
    print(
        f"  ours, 250k-pixel sample ({rec_s.iterations:2d} it.){t_cal_s:8.3f}  "
        f"{t_cal_s / t_cv_cal:11.3f}  {resp_err(rec_s.inverse_response):8.4f}"
    )

    # --- merges ---
    merge_cv = cv2.createMergeRobertson()
    resp32 = rec.inverse_response.astype(np.float32).reshape(256, 1, 3)
    t_cv, hdr_cv = best(lambda: merge_cv.process(images, times, cv_resp), args.repeat)
    t_cv_ours_resp, hdr_cv2 = best(lambda: merge_cv.process(images, times, resp32), args.repeat)
    t_ours, ours = best(
        lambda: merge_known_response(images, times, rec.inverse_response), args.repeat
    )

    inv = rec.inverse_response
    scale = float(inv[-1].max())

    def thesis():  # what `python -m engine hdr --response FILE` does after reading the files
        merged, _ = merge_device_rgb(
            None, images, times, 0.98, 0.002, tables=inv / scale, max_value=255.0
        )
        return merged

    t_th, th = best(thesis, args.repeat)
    th_rgb = th.xyz * scale  # back to the shared units

    # OpenCV's merge is in BGR-agnostic channel order (it works per channel): same as ours
    resolved = (
        ~ours.unresolved
        & ~th.unresolved
        & np.all(hdr_cv > 0, axis=-1)
        & np.all(np.isfinite(hdr_cv), axis=-1)
    )
    print(
        f"\nmerge (pixels resolved by all: {resolved.mean() * 100:.2f} %)"
        "                 seconds  ours/OpenCV  rel RMS   median |rel|"
    )
    rows = [
        ("OpenCV MergeRobertson, OpenCV's response", t_cv, hdr_cv),
        ("OpenCV MergeRobertson, our response", t_cv_ours_resp, hdr_cv2),
        ("ours merge_known_response, our response", t_ours, ours.radiance),
        ("thesis §5.3 (device RGB), our response", t_th, th_rgb),
    ]
    for name, t, img in rows:
        rms, med = errors(img, x_true, resolved)
        print(f"  {name:<46} {t:8.3f}  {t / t_cv:11.3f}  {rms:7.4f}  {med:9.4f}")
    total_cv, total_ours = t_cv_cal + t_cv, t_cal + t_ours
    print(
        f"\nrecovery + merge: OpenCV {total_cv:.3f} s, ours {total_ours:.3f} s, ratio "
        f"{total_ours / total_cv:.3f} (sampled recovery: {(t_cal_s + t_ours) / total_cv:.3f})"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
