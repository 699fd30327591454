"""Tolerance classes of colour difference, and tables of how many fall in each.

The classes are those of the study (ΔE*ab), plus ``beyond D``. Intervals are
closed on the right: a class ``lo-hi`` holds ``lo < ΔE <= hi``, and the first
one holds ``0 <= ΔE <= 0.2``. So "within class B" reads as ``ΔE <= 6.5``, the
way the study states it, and a difference of exactly 0.2 is indiscernible.
``beyond D`` holds ``ΔE > 25``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim.errors import ColourInputError


@dataclass(frozen=True)
class ToleranceClass:
    name: str
    lo: float
    hi: float
    meaning: str


TOLERANCE_CLASSES = (
    ToleranceClass("indiscernible", 0.0, 0.2, "within the error of calibrated instruments"),
    ToleranceClass("identification limit", 0.2, 0.4, "a trained observer can just tell"),
    ToleranceClass("AAA", 0.4, 0.8, "strictest visual tolerance that can be specified"),
    ToleranceClass("AA", 0.8, 1.6, "barely visible side by side"),
    ToleranceClass("A", 1.6, 3.2, 'hardly noticed side by side; "the same colour"'),
    ToleranceClass("B", 3.2, 6.5, "the same colour at the impression level"),
    ToleranceClass("C", 6.5, 13.0, "about one step of a standard colour chart"),
    ToleranceClass("D", 13.0, 25.0, "a different colour name beyond this"),
    ToleranceClass("beyond D", 25.0, float("inf"), "a different colour"),
)
CLASS_NAMES = tuple(c.name for c in TOLERANCE_CLASSES)
CLASS_B_LIMIT = TOLERANCE_CLASSES[CLASS_NAMES.index("B")].hi
"""ΔE*ab at the upper edge of class B: "within class B" is ΔE*ab <= 6.5, as the study says."""
UPPER_EDGES = np.array([c.hi for c in TOLERANCE_CLASSES[:-1]])


def classify(delta_E) -> np.ndarray:
    """Index into :data:`TOLERANCE_CLASSES` of each ΔE (any shape, int64).

    Examples
    --------
    >>> [CLASS_NAMES[i] for i in classify([0.0, 0.2, 0.2001, 6.5, 25.0, 30.0])]
    ['indiscernible', 'indiscernible', 'identification limit', 'B', 'D', 'beyond D']
    """
    delta_E = np.asarray(delta_E, dtype=np.float64)
    if not np.all(delta_E >= 0):  # also catches NaN
        bad = np.flatnonzero(~(delta_E.reshape(-1) >= 0))[0]
        raise ColourInputError(
            f"delta E #{bad} is {delta_E.reshape(-1)[bad]}: a colour difference is a "
            "non-negative number"
        )
    return np.searchsorted(UPPER_EDGES, delta_E, side="left")


def class_counts(delta_E) -> np.ndarray:
    """(9,) number of ΔE values in each class."""
    return np.bincount(classify(delta_E).reshape(-1), minlength=len(TOLERANCE_CLASSES))


def tolerance_table(delta_E, illuminance_error=None, delta_uv=None) -> list[dict]:
    """One row per class: name, lo, hi, count, fraction, cumulative_fraction; given each
    pattern's ``illuminance_error`` (relative) and ``delta_uv``, also the class's
    ``illuminance_error_percent`` (:func:`signed_statistics`) and ``delta_uv``
    (:func:`summary_statistics`), None entries for an empty class."""
    index = classify(delta_E).reshape(-1)
    counts = np.bincount(index, minlength=len(TOLERANCE_CLASSES))
    total = int(counts.sum())
    fractions = counts / total if total else np.zeros(len(counts))
    cumulative = np.cumsum(fractions)
    rows = [
        {
            "name": c.name,
            "lo": c.lo,
            "hi": c.hi if np.isfinite(c.hi) else None,
            "count": int(n),
            "fraction": float(f),
            "cumulative_fraction": float(cf),
        }
        for c, n, f, cf in zip(TOLERANCE_CLASSES, counts, fractions, cumulative, strict=True)
    ]
    if illuminance_error is not None:
        percent = 100 * np.asarray(illuminance_error, dtype=np.float64).reshape(-1)
        for k, row in enumerate(rows):
            row["illuminance_error_percent"] = signed_statistics(percent[index == k])
    if delta_uv is not None:
        duv = np.asarray(delta_uv, dtype=np.float64).reshape(-1)
        for k, row in enumerate(rows):
            chosen = duv[index == k]
            row["delta_uv"] = summary_statistics(chosen[np.isfinite(chosen)])
    return rows


def summary_statistics(values) -> dict:
    """mean, median, p95 and max of a 1-D array of ΔE."""
    values = np.asarray(values, dtype=np.float64).reshape(-1)
    if values.size == 0:
        return {"mean": None, "median": None, "p95": None, "max": None}
    return {
        "mean": float(values.mean()),
        "median": float(np.median(values)),
        "p95": float(np.percentile(values, 95)),
        "max": float(values.max()),
    }


def signed_statistics(values) -> dict:
    """mean, median, min, max and the 95th percentile of ``|value|`` of a 1-D array of
    signed errors (an illuminance error in %), NaN entries left out (None when none)."""
    values = np.asarray(values, dtype=np.float64).reshape(-1)
    values = values[np.isfinite(values)]
    if values.size == 0:
        return {"mean": None, "median": None, "min": None, "max": None, "abs_p95": None}
    return {
        "mean": float(values.mean()),
        "median": float(np.median(values)),
        "min": float(values.min()),
        "max": float(values.max()),
        "abs_p95": float(np.percentile(np.abs(values), 95)),
    }


def _number(value, form: str) -> str:
    return "-" if value is None else format(value, form)


def format_table(rows: list[dict]) -> str:
    """The tolerance table as aligned text, as the CLI prints it; with the class's mean
    illuminance error (%) and mean Δu'v' where the rows hold them."""
    extra = "illuminance_error_percent" in rows[0] if rows else False
    head = f"{'class':<22}{'ΔE*ab':>14}{'count':>8}{'fraction':>10}{'cumulative':>12}"
    lines = [head + (f"{'E error %':>11}{'Δuv mean':>10}" if extra else "")]
    for row in rows:
        hi = "inf" if row["hi"] is None else f"{row['hi']:.1f}"
        span = f"{row['lo']:.1f}-{hi}"
        line = (f"{row['name']:<22}{span:>14}{row['count']:>8}{row['fraction']:>10.4f}"
                f"{row['cumulative_fraction']:>12.4f}")
        if extra:
            line += (f"{_number(row['illuminance_error_percent']['mean'], '+.2f'):>11}"
                     f"{_number(row.get('delta_uv', {}).get('mean'), '.4f'):>10}")
        lines.append(line)
    return "\n".join(lines)
