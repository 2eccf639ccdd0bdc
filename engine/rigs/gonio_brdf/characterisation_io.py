"""The float characterisation (:class:`.colour_chart.Characterisation`) as a JSON file.

Format ``acqlab-characterisation-1`` (what ``python -m engine hdr --colour CHAR.json`` reads)::

    {
      "format": "acqlab-characterisation-1",
      "method": "Cheung 2004" | "Finlayson 2015",
      "options": {"terms": 3}            # Cheung 2004: terms in 3, 4, 5, 7, 8, 10, 11, 14,
                                         #   16, 17, 19, 20, 22, 35 (default 3)
                 | {"degree": 2,         # Finlayson 2015: degree 1-4 (default 1),
                    "root_polynomial_expansion": true},   # optional, default true
      "matrix": [[...], [...], [...]]    # 3 rows × the expansion's term count, finite
    }

The matrix maps the expanded camera RGB to XYZ (``colour.characterisation``'s
``apply_matrix_colour_correction``); its column count must match the expansion: Cheung 2004
``terms``; Finlayson 2015 root-polynomial 3, 6, 13, 22 for degree 1-4 (plain polynomial:
3, 10, 20, 35). Extra top-level keys (e.g. a ``"note"`` or the chart ΔE) are kept out of
the way: they are allowed and ignored. Every problem is reported at once (BadInput naming
the file, the key, the value and what is allowed).
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import numpy as np

from ...atomic import write_json
from ...errors import BadInput
from .colour_chart import Characterisation

FORMAT = "acqlab-characterisation-1"
CHEUNG_TERMS = (3, 4, 5, 7, 8, 10, 11, 14, 16, 17, 19, 20, 22, 35)
# columns of Finlayson 2015's expansion per degree: (root-polynomial, polynomial)
FINLAYSON_COLUMNS = {1: (3, 3), 2: (6, 10), 3: (13, 20), 4: (22, 35)}
METHODS = ("Cheung 2004", "Finlayson 2015")


def expected_columns(method: str, options: dict) -> int:
    if method == "Cheung 2004":
        return int(options.get("terms", 3))
    degree = int(options.get("degree", 1))
    root = bool(options.get("root_polynomial_expansion", True))
    return FINLAYSON_COLUMNS[degree][0 if root else 1]


def characterisation_to_json(char: Characterisation) -> dict:
    return {
        "format": FORMAT,
        "method": char.method,
        "options": dict(char.options),
        "matrix": np.asarray(char.matrix, dtype=float).tolist(),
    }


def save_characterisation(path: str | os.PathLike, char: Characterisation) -> Path:
    """Write ``char`` as ``acqlab-characterisation-1`` JSON (atomic); checked first."""
    doc = characterisation_to_json(char)
    problems = check_characterisation(doc, f"characterisation for {path}")
    if problems:
        raise BadInput(problems)
    write_json(path, doc)
    return Path(path)


def check_characterisation(doc, where: str) -> list[str]:
    """Every problem of a parsed characterisation document (empty: none)."""
    if not isinstance(doc, dict):
        return [f"{where}: the top level is {type(doc).__name__}; expected a JSON object"]
    problems: list[str] = []
    fmt = doc.get("format")
    if fmt != FORMAT:  # another kind of file: its other keys mean nothing here
        return [f"{where}: format = {fmt!r}; expected {FORMAT!r} (see docs/gonio-brdf.md)"]
    method = doc.get("method")
    if method not in METHODS:
        problems.append(f"{where}: method = {method!r}; allowed: {', '.join(map(repr, METHODS))}")
    options = doc.get("options", {})
    if not isinstance(options, dict):
        problems.append(f"{where}: options = {options!r}; expected an object")
        options = {}
    if method == "Cheung 2004":
        unknown = set(options) - {"terms"}
        terms = options.get("terms", 3)
        if isinstance(terms, bool) or terms not in CHEUNG_TERMS:
            problems.append(
                f"{where}: options.terms = {terms!r}; allowed for Cheung 2004: "
                f"{', '.join(map(str, CHEUNG_TERMS))}"
            )
    elif method == "Finlayson 2015":
        unknown = set(options) - {"degree", "root_polynomial_expansion"}
        degree = options.get("degree", 1)
        if isinstance(degree, bool) or degree not in FINLAYSON_COLUMNS:
            problems.append(
                f"{where}: options.degree = {degree!r}; allowed for Finlayson 2015: 1, 2, 3, 4"
            )
        rpe = options.get("root_polynomial_expansion", True)
        if not isinstance(rpe, bool):
            problems.append(
                f"{where}: options.root_polynomial_expansion = {rpe!r}; expected true or false"
            )
    else:
        unknown = set()
    if unknown:
        problems.append(f"{where}: unknown options {sorted(unknown)} for method {method!r}")
    matrix = doc.get("matrix")
    rows_ok = (
        isinstance(matrix, list)
        and len(matrix) == 3
        and all(isinstance(r, list) and len(r) == len(matrix[0]) for r in matrix)
    )
    if not rows_ok:
        problems.append(
            f"{where}: matrix must be 3 rows of equal length (a list of 3 lists of numbers)"
        )
    else:
        bad = [
            v
            for r in matrix
            for v in r
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v)
        ]
        if bad:
            problems.append(f"{where}: matrix has non-numbers or non-finite values: {bad[:3]}")
        if not problems:
            want = expected_columns(method, options)
            if len(matrix[0]) != want:
                problems.append(
                    f"{where}: matrix is 3×{len(matrix[0])}; {method} with options {options} "
                    f"needs 3×{want}"
                )
    return problems


def load_characterisation(path: str | os.PathLike) -> Characterisation:
    """Read an ``acqlab-characterisation-1`` file (BadInput on every problem found)."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise BadInput(f"{p}: cannot be read ({exc.strerror or exc})") from exc
    except UnicodeDecodeError as exc:
        raise BadInput(f"{p}: is not UTF-8 text; expected a JSON characterisation") from exc
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise BadInput(
            f"{p}: is not valid JSON (line {exc.lineno}, column {exc.colno}: {exc.msg})"
        ) from exc
    problems = check_characterisation(doc, str(p))
    if problems:
        raise BadInput(problems)
    options = dict(doc.get("options", {}))
    return Characterisation(doc["method"], np.asarray(doc["matrix"], dtype=float), options)
