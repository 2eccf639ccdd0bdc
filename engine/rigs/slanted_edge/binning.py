"""The superresolution edge profile ("ESF" of a range scanner) and its binning (thesis §4.2.2-4.2.3).

Every point near the edge projected into the plane perpendicular to it (abscissa across the
edge, ordinate along the bisector), the scanner's sample spacing across the edge (which sets
the Nyquist frequency and the bins), the choice of ``2^n`` bins, bin means, and the line spread
function from the profile's second difference on fine bins. See docs/slanted-edge.md
("Analysis"), docs/mtf-estimators.md and docs/equations.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from ...errors import BadInput
from .planes import MIN_FACE_POINTS, TRIM_K, FacePlanes, bin_medians, normal_angle_deg

MIN_BINS_LOG2 = 4
MAX_BINS_LOG2 = 16
OUTLIER_K = 6.0  # gross outliers at the edge, in noise standard deviations


def sample_spacing(pts: np.ndarray, planes: FacePlanes) -> float:
    """Δ: the mean step between grid neighbours across the edge, perpendicular to the edge in
    the profile plane (thesis §4.2.1: "the average distance between neighboring points").

    Neighbours along the grid axis that crosses the edge (columns for a vertical edge, rows for
    a horizontal one), both reliable points on a face. The step is the neighbour vector's
    component along the profile's abscissa ``e_a``: neither its rise along the bisector (the
    faces are inclined) nor its shift along the edge counts. The shift along the edge comes
    from the slant (``Δ·sin(slant)``) and, in a triangulation scanner, from the laser plane's
    tilt (a face's change of depth along a scan line moves the point along the edge); keeping
    it overstated Δ by about 4 % on the simulated VI-910.
    """
    hgt, wid, _ = pts.shape
    inl = np.zeros(hgt * wid, dtype=bool)
    inl[planes.valid_index[planes.reliable]] = True
    inl = inl.reshape(hgt, wid)
    if planes.frame.kind == "vertical":
        v = (pts[:, 1:] - pts[:, :-1])[inl[:, 1:] & inl[:, :-1]]
    else:
        v = (pts[:-1, :] - pts[1:, :])[inl[:-1, :] & inl[1:, :]]
    if v.shape[0] < 10:
        raise BadInput(
            "points: fewer than 10 pairs of neighbouring points on the faces; cannot measure "
            "the sample spacing"
        )
    return float(np.mean(np.abs(v @ planes.frame.e_a)))


def profile_points(planes: FacePlanes, spacing0: float) -> tuple[np.ndarray, list[str]]:
    """Which valid points make the superresolution profile (§4.2.2): everything near the edge
    that is not a gross outlier, and the points beyond the band that lie on their face.

    Gross outliers in the band (spikes of mixed pixels at the edge) are farther from the median
    of their bin of width Δ/4 than ``OUTLIER_K`` noise sigmas plus the profile's own rise over a
    bin. Returns the mask over the valid points and warnings.
    """
    frame, a, h = planes.frame, planes.abscissa, planes.ordinate
    c, band = frame.c, planes.band_mm
    dev = np.abs(h + c * np.abs(a))
    tol_face = TRIM_K * np.where(a * planes.side1 > 0, planes.scales[0], planes.scales[1])
    lenient = c * band + 6.0 * max(planes.rms)
    use = np.where(np.abs(a) <= band, dev < lenient, np.abs(planes.residual) < tol_face)
    warnings = []
    near = np.flatnonzero(use & (np.abs(a) <= band))
    if near.size:
        noise_h = max(planes.scales) / math.cos(math.radians(0.5 * normal_angle_deg(frame)))
        tol_bin = OUTLIER_K * noise_h + c * 0.25 * spacing0
        r_near = h[near] + c * np.abs(a[near])
        spike = np.abs(r_near - _bin_median(a[near], r_near, 0.25 * spacing0)) > tol_bin
        use[near[spike]] = False
        if spike.any():
            warnings.append(
                f"{int(spike.sum())} gross outliers at the edge (more than {tol_bin:.3g} mm from "
                "their neighbours) left out of the profile"
            )
    return use, warnings


def _bin_median(a: np.ndarray, r: np.ndarray, w: float) -> np.ndarray:
    """For each point, the median of ``r`` over the points of its bin ``floor(a/w)``."""
    k = np.floor(a / w).astype(np.intp)
    k -= k.min()
    return bin_medians(k, r, int(k.max()) + 1)[k]


def bins_log2_for(a: np.ndarray, w: float, bins_log2: int) -> int:
    """``n`` of the ``2^n`` bins of width ``w`` (§4.2.3): the asked-for one if the profile
    covers it, else (``bins_log2 = 0``) the largest power of two the profile covers on both
    sides of the peak with at least 8 points per bin on average."""
    pos, neg = a[a > 0], -a[a < 0]
    if pos.size < MIN_FACE_POINTS or neg.size < MIN_FACE_POINTS:
        raise BadInput("the profile has too few points on one side of the edge")
    reach = min(float(np.percentile(pos, 99.5)), float(np.percentile(neg, 99.5))) - w
    max_log2 = int(math.floor(math.log2(max(2.0 * reach / w, 1.0))))
    if bins_log2 == 0:
        by_points = int(math.floor(math.log2(max(a.size / 8.0, 1.0))))
        nlog = min(max_log2, by_points, MAX_BINS_LOG2)
        if nlog < 5:
            raise BadInput(
                f"the profile covers only ±{reach:.3g} mm around the edge "
                f"({max(2 * reach / w, 0):.0f} bins of {w:.3g} mm); need at least 32 bins: scan "
                "wider faces"
            )
        return nlog
    if bins_log2 > max_log2:
        raise BadInput(
            f"bins_log2 = {bins_log2} needs ±{2**bins_log2 * w / 2:.3g} mm of profile on each "
            f"side of the edge but the scan covers ±{reach:.3g} mm; use bins_log2 <= "
            f"{max_log2} or 0"
        )
    return int(bins_log2)


@dataclass
class Bins:
    """Bin means of a profile (§4.2.3)."""

    centres: np.ndarray
    mean_h: np.ndarray  # mean ordinate per bin (empty bins interpolated)
    mean_a: np.ndarray  # mean abscissa per bin (the centre for empty bins)
    mean_p: np.ndarray  # mean perfect ordinate at the same abscissae
    count: np.ndarray
    empty: int


def bin_profile(a: np.ndarray, h: np.ndarray, c: float, w: float, first: int, nb: int) -> Bins:
    """Mean of the points in bins ``[(first + j)·w, (first + j + 1)·w)``, ``j = 0..nb−1``,
    and of the perfect profile ``−c|a|`` at the same abscissae."""
    k = np.floor(a / w).astype(np.intp) - first
    sel = (k >= 0) & (k < nb)
    k, a, h = k[sel], a[sel], h[sel]
    cnt = np.bincount(k, minlength=nb).astype(np.float64)
    s_h = np.bincount(k, weights=h, minlength=nb)
    s_a = np.bincount(k, weights=a, minlength=nb)
    s_p = np.bincount(k, weights=np.abs(a), minlength=nb) * -c
    centres = (first + np.arange(nb) + 0.5) * w
    fill = cnt > 0
    if not fill.any():
        raise BadInput("the profile has no points in the bins around the edge")
    mh = np.interp(centres, centres[fill], s_h[fill] / cnt[fill])
    mp = np.interp(centres, centres[fill], s_p[fill] / cnt[fill])
    ma = centres.copy()
    ma[fill] = s_a[fill] / cnt[fill]
    return Bins(centres, mh, ma, mp, cnt, int(nb - np.count_nonzero(fill)))


def box_values(b: Bins) -> np.ndarray:
    """Bin means corrected to first order for where the points sit in the bin.

    ``mean − slope·(mean abscissa − centre)``: with the slant's phase pattern the points of a bin
    are not spread evenly over it, and on the roof's slopes (±c) an offset of the mean abscissa
    of ``δ`` shifts the mean by ``c·δ``. After the correction a bin value is the box average over
    the bin to second order.
    """
    slope = np.gradient(b.mean_h, b.centres)
    return b.mean_h - slope * (b.mean_a - b.centres)


@dataclass
class FineLsf:
    """The LSF on fine bins of Δ/4: the profile's second difference (docs/mtf-estimators.md)."""

    bins: Bins
    bin_width_mm: float
    reach_mm: float  # the fine bins cover ±reach
    lsf: np.ndarray  # second difference of the box values, per mm (0 at the two end bins)
    sigma_mm: float  # rms width, from the area between the box values and the perfect roof


@dataclass
class EdgeProfile:
    """The superresolution profile inside the ``2^n`` bins around the peak (§4.2.2-4.2.3)."""

    abscissa_mm: np.ndarray
    ordinate_mm: np.ndarray  # convex (ridge) orientation
    slope: float  # c = cot(α/2): the perfect profile is −c·|a|
    spacing_mm: float  # Δ, see sample_spacing
    bins: int  # N = 2^n
    sigma_hint_mm: float  # the LSF width found while fitting the planes

    @property
    def bin_width_mm(self) -> float:
        """``w = Δ/2``: twofold oversampling against the Nyquist frequency (§4.2.3)."""
        return 0.5 * self.spacing_mm

    @property
    def half_width_mm(self) -> float:
        return self.bins * self.bin_width_mm / 2.0

    @cached_property
    def fine(self) -> FineLsf:
        """Fine bins (Δ/4, ISO 12233's oversampling) over the central part, box values, and
        their second difference ``[1, −2, 1]/w²``: the LSF at the bin centres."""
        c, spacing = self.slope, self.spacing_mm
        wl = 0.25 * spacing
        reach = min(
            self.half_width_mm - self.bin_width_mm, max(20.0 * spacing, 12.0 * self.sigma_hint_mm)
        )
        first = -int(math.ceil(reach / wl))
        fb = bin_profile(self.abscissa_mm, self.ordinate_mm, c, wl, first, -2 * first)
        xb = box_values(fb)
        var = -(xb + c * np.abs(fb.centres)).sum() * wl / c
        lsf = np.zeros_like(xb)
        lsf[1:-1] = (xb[2:] - 2.0 * xb[1:-1] + xb[:-2]) / (wl * wl)
        return FineLsf(fb, wl, reach, lsf, math.sqrt(var) if var > 0 else 0.0)
