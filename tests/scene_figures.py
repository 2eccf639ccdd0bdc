"""The figures a scene's regression test tracks, and their tolerances, from the rig registry.

Each rig kind declares its figures (``RigKind.figures``) and what counts as a regression of
each (``RigKind.figure_specs``); nothing here names a kind.
"""

from __future__ import annotations

from engine.rigs import get_kind


def scene_figures(summary: dict) -> dict[str, float]:
    """Flat name → value map of the tracked figures of one scene run."""
    return get_kind(summary["kind"]).scene_figures(summary["validation"])


def tolerance_for(kind: str, name: str, values: list[float]) -> dict:
    """The tolerance of figure ``name`` of a ``kind`` scene, from its values over several seeds.

    The rule (``FigureSpec.tolerance``): four standard deviations of the seed-to-seed spread,
    at least the figure's floor (room for platform rounding: llvm and scalar variants round
    differently), at most its cap — the change a user of the rig would call a regression. The
    test re-runs the scene's own seed, so on one platform the figure reproduces exactly and a
    cap below the seed spread cannot make the test flaky; it only keeps a noisy figure from
    hiding a regression.
    """
    import statistics

    spread = statistics.pstdev(values) if len(values) > 1 else 0.0
    tol, why = get_kind(kind).figure_spec(name).tolerance(values[0], spread)
    return {"abs": tol, "why": f"{why} (spread over {len(values)} seeds)"}
