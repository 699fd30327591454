"""Property tests: nothing but a PhotometryError (or a table) comes out of the readers.

Valid files of both formats are generated (any version, symmetry case, grid,
factors, line ends, delimiters), then mutated: lines deleted, duplicated,
swapped or replaced by garbage, garbage inserted, a number changed (counts
included), the text truncated, line ends mixed. Whatever comes of it, the
reader must either return a sound table or raise
:class:`~sim.errors.PhotometryError`; a successful table is also sampled
and integrated, which must not fail either.

10^4 mutated files in all, 5000 per format (11-20 s per format on the
2-core machine; see docs/photometry.md), plus 400 unmutated files whose
values must come back exactly.
"""

import numpy as np
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from sim.errors import PhotometryError
from sim.photometry import parse_ies, parse_ldt
from tests.photometry.generate import (
    CASE_DISTRIBUTIONS,
    ISYM_DISTRIBUTIONS,
    Distribution,
    ies_text,
    ldt_text,
)

MUTATED = settings(max_examples=5_000, deadline=None,
                   suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
VALID = settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])

NEWLINES = st.sampled_from(["\r\n", "\n", "\r"])
SCALE = st.floats(min_value=1e-3, max_value=1e3, allow_nan=False)


@st.composite
def distributions(draw, base: Distribution) -> Distribution:
    return Distribution(base.name, i0=base.i0 * draw(SCALE), n=base.n, k=base.k, a=base.a,
                        phi_deg=base.phi_deg, b=base.b, psi_deg=base.psi_deg)


@st.composite
def ies_files(draw):
    case = draw(st.sampled_from(sorted(CASE_DISTRIBUTIONS)))
    version = draw(st.sampled_from(["", "IESNA91", "IESNA:LM-63-1995", "IESNA:LM-63-2002",
                                    "IES:LM-63-2019"]))
    dist = draw(distributions(CASE_DISTRIBUTIONS[case]))
    params = dict(
        version=version, newline=draw(NEWLINES), multiplier=draw(SCALE),
        ballast=draw(st.floats(0.5, 1.2)), second=draw(st.floats(0.5, 1.2)),
        lumens=draw(st.sampled_from([-1.0, 1000.0, 2500.5])),
        gamma_step=draw(st.sampled_from([15.0, 22.5, 30.0, 45.0])),
        gamma_max=draw(st.sampled_from([90.0, 180.0])),
        c_step=draw(st.sampled_from([30.0, 45.0, 90.0])),
        per_line=draw(st.integers(1, 12)), separator=draw(st.sampled_from([" ", ",", ", ", "\t"])),
    )
    return ies_text(dist, case, **params), dist, params


@st.composite
def ldt_files(draw):
    isym = draw(st.integers(0, 4))
    dist = draw(distributions(ISYM_DISTRIBUTIONS[isym]))
    n_sets = draw(st.integers(1, 3))
    sets = tuple((draw(st.sampled_from([1, 2, -1])), draw(st.floats(10.0, 1e5)))
                 for _ in range(n_sets))
    params = dict(
        newline=draw(NEWLINES), lamp_sets=sets, conversion=draw(st.floats(0.5, 2.0)),
        c_step=draw(st.sampled_from([30.0, 45.0, 90.0])),
        gamma_step=draw(st.sampled_from([15.0, 22.5, 30.0, 45.0])),
        gamma_max=draw(st.sampled_from([90.0, 180.0])),
    )
    if isym == 1:
        params["mc"] = draw(st.sampled_from([1, 4, 12]))
    return ldt_text(dist, isym, **params), dist, params


GARBAGE = st.one_of(
    st.text(alphabet="0123456789+-.eE, \t[]=TILNOEXabc;#\u00e9\u2028\x00\x0c", max_size=30),
    st.sampled_from(["nan", "inf", "-inf", "1e309", "-0", "0", "-1", "1e-300", "99999999",
                     "TILT=NONE", "TILT=INCLUDE", "[TEST] x", "IESNA:LM-63-2002", "1,5", "",
                     "0x10", "1_000", "  ", "360", "180", "90", "270", "3", "4"]),
)


@st.composite
def mutated(draw, files):
    text, _, _ = draw(files)
    lines = text.splitlines(keepends=True) or [""]
    for _ in range(draw(st.integers(1, 4))):
        kind = draw(st.sampled_from(["delete", "duplicate", "swap", "replace", "insert",
                                     "token", "token", "truncate", "newline"]))
        i = draw(st.integers(0, len(lines) - 1))
        if kind == "delete" and len(lines) > 1:
            del lines[i]
        elif kind == "duplicate":
            lines.insert(i, lines[i])
        elif kind == "swap":
            j = draw(st.integers(0, len(lines) - 1))
            lines[i], lines[j] = lines[j], lines[i]
        elif kind == "replace":
            lines[i] = draw(GARBAGE) + "\n"
        elif kind == "insert":
            lines.insert(i, draw(GARBAGE) + "\n")
        elif kind == "token":
            tokens = lines[i].split()
            if tokens:
                t = draw(st.integers(0, len(tokens) - 1))
                tokens[t] = draw(st.one_of(GARBAGE, st.integers(-3, 400).map(str),
                                           st.just(tokens[t] + "0"), st.just(tokens[t][:-1])))
                lines[i] = " ".join(tokens) + "\n"
        elif kind == "truncate":
            joined = "".join(lines)
            cut = draw(st.integers(0, len(joined)))
            lines = joined[:cut].splitlines(keepends=True) or [""]
        elif kind == "newline":
            lines[i] = lines[i].rstrip("\r\n") + draw(NEWLINES)
    return "".join(lines)


def _sound(table):
    """A table that parsed must be finite, non-negative and usable everywhere."""
    assert np.all(np.isfinite(table.candela)) and np.all(table.candela >= 0)
    c = np.array([0.0, 45.0, 123.4, 359.9, 360.0, 0.0])
    g = np.array([0.0, 30.0, 89.9, 90.0, 135.0, 180.0])
    values = table.interpolate(c, g)
    assert np.all(np.isfinite(values)) and np.all(values >= 0)
    assert np.isfinite(table.flux_lm) and table.flux_lm >= 0


def _read(parse, text, name):
    try:
        table = parse(text, name)
    except PhotometryError as error:
        assert str(error).startswith(f"{name}: ")
        assert error.line is None or error.line >= 1
        event("refused")
        return None
    _sound(table)
    event("read")
    return table


@MUTATED
@given(mutated(ies_files()))
def test_mutated_ies_files_raise_nothing_but_photometry_error(text):
    _read(parse_ies, text, "fuzz.ies")


@MUTATED
@given(mutated(ldt_files()))
def test_mutated_ldt_files_raise_nothing_but_photometry_error(text):
    _read(parse_ldt, text, "fuzz.ldt")


def _check_nodes(table, dist):
    c, g = np.meshgrid(table.c_deg, table.gamma_deg, indexing="ij")
    np.testing.assert_allclose(table.candela, dist(c, g), rtol=1e-12, atol=1e-9 * dist.i0)


@VALID
@given(ies_files())
def test_generated_ies_files_read_back_exactly(generated):
    text, dist, _ = generated
    table = _read(parse_ies, text, "gen.ies")
    _check_nodes(table, dist)


@VALID
@given(ldt_files())
def test_generated_ldt_files_read_back_exactly(generated):
    text, dist, _ = generated
    table = _read(parse_ldt, text, "gen.ldt")
    _check_nodes(table, dist)
