import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from sim.colour.tolerance import CLASS_NAMES, TOLERANCE_CLASSES, classify, tolerance_table


def test_nine_classes_of_the_study_in_order():
    assert CLASS_NAMES == ("indiscernible", "identification limit", "AAA", "AA", "A", "B", "C",
                           "D", "beyond D")
    edges = [(c.lo, c.hi) for c in TOLERANCE_CLASSES]
    assert edges[:8] == [(0.0, 0.2), (0.2, 0.4), (0.4, 0.8), (0.8, 1.6), (1.6, 3.2), (3.2, 6.5),
                         (6.5, 13.0), (13.0, 25.0)]


@pytest.mark.parametrize("dE, name", [
    (0.0, "indiscernible"), (0.2, "indiscernible"), (np.nextafter(0.2, 1), "identification limit"),
    (0.4, "identification limit"), (3.2, "A"), (6.5, "B"), (np.nextafter(6.5, 7), "C"),
    (25.0, "D"), (np.nextafter(25.0, 26), "beyond D"), (1e9, "beyond D"),
])
def test_intervals_are_closed_on_the_right(dE, name):
    assert CLASS_NAMES[int(classify(dE))] == name


@pytest.mark.parametrize("bad", [np.nan, -0.1])
def test_nan_or_negative_delta_e_is_refused(bad):
    with pytest.raises(ValueError, match="non-negative"):
        classify([1.0, bad])


def test_table_counts_fractions_and_cumulative():
    rows = tolerance_table([0.1, 0.3, 0.3, 5.0, 30.0])
    counts = {r["name"]: r["count"] for r in rows}
    assert counts["indiscernible"] == 1 and counts["identification limit"] == 2
    assert counts["B"] == 1 and counts["beyond D"] == 1
    assert rows[1]["fraction"] == pytest.approx(0.4)
    assert rows[1]["cumulative_fraction"] == pytest.approx(0.6)
    assert rows[-1]["cumulative_fraction"] == pytest.approx(1.0)
    assert rows[-1]["hi"] is None


@given(st.lists(st.floats(0, 1e6, allow_nan=False), min_size=2, max_size=50))
def test_property_class_is_monotone_in_delta_e(values):
    values = np.sort(values)
    assert np.all(np.diff(classify(values)) >= 0)
