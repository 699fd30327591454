"""Our EULUMDAT reader against eulumdat-py (module ``pyldt``, MIT), every Isym.

pyldt returns the stored intensities in cd/klm expanded to all Mc planes of
the file's C angles; ours are in cd on C 0..360. Skipped where pyldt is not
installed (it is in the test extras, so CI runs it).
"""

import numpy as np
import pytest

from sim.photometry import read_ldt
from tests.photometry.generate import ISYM_DISTRIBUTIONS, ldt_text

pyldt = pytest.importorskip("pyldt", reason="eulumdat-py (module pyldt) is not installed")


@pytest.mark.parametrize("newline", ["\r\n", "\n"], ids=["CRLF", "LF"])
@pytest.mark.parametrize("isym", [0, 1, 2, 3, 4])
def test_same_intensities_as_pyldt(isym, newline, tmp_path):
    flux, conversion = 1800.0, 1.0
    path = tmp_path / f"isym{isym}.ldt"
    path.write_bytes(ldt_text(ISYM_DISTRIBUTIONS[isym], isym, newline=newline,
                              lamp_sets=((2, flux),), mc=24).encode("latin-1"))
    theirs = pyldt.LdtReader.read(path)
    ours = read_ldt(path)
    c_theirs = np.asarray(theirs.header.c_angles)
    g_theirs = np.asarray(theirs.header.g_angles)
    cd_theirs = np.asarray(theirs.intensities) * flux * conversion / 1000.0
    assert cd_theirs.shape == (24, g_theirs.size)
    c, g = np.meshgrid(c_theirs, g_theirs, indexing="ij")
    np.testing.assert_allclose(ours.interpolate(c, g), cd_theirs, rtol=1e-12, atol=1e-12)
    assert theirs.header.isym == isym
