"""Write the photometric fixtures in fixtures/photometry/ from analytic distributions.

Run from anywhere: ``python -m tests.photometry.make_fixtures`` (from the
repository root) or ``python tests/photometry/make_fixtures.py``. The test
``tests/photometry/test_fixtures.py`` checks that the files on disk are what
this script writes, byte for byte.
"""

from __future__ import annotations

import sys
from pathlib import Path

if __package__ in (None, ""):  # run as a script: make the repository importable
    sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from tests.photometry.generate import (  # noqa: E402
    ASYMMETRIC,
    BATWING,
    C0_C180,
    C90_C270,
    QUADRANT,
    Distribution,
    ies_text,
    ldt_text,
)

FIXTURE_DIR = Path(__file__).resolve().parents[2] / "fixtures" / "photometry"

LAB_LUMINAIRE = "VIRTUAL RGBY LED downlight, batwing cos g (1 + 2 sin^2 g)"
"""The virtual lab's ceiling downlight: rotationally symmetric broad batwing, peak 1414 cd at
gamma = 45, 1000 cd on its axis, flux 2 pi 1000 lm = 6283.19 lm, nothing above the horizon."""

# name -> (distribution, text); the distribution is what the file must read back as
FIXTURES: dict[str, tuple[Distribution, str]] = {
    "virtual-lab-downlight.ies": (BATWING, ies_text(
        BATWING, "rotational", version="IES:LM-63-2019", newline="\r\n", lumens=-1,
        gamma_step=2.5, gamma_max=90.0, luminaire=LAB_LUMINAIRE)),
    "virtual-lab-downlight.ldt": (BATWING, ldt_text(
        BATWING, 1, newline="\r\n", lamp_sets=((-1, BATWING.flux_lm),), gamma_step=2.5,
        gamma_max=180.0, name="virtual-lab-downlight.ldt", luminaire=LAB_LUMINAIRE)),
    "bilateral-c0-c180.ies": (C0_C180, ies_text(
        C0_C180, "C0-C180", version="IESNA:LM-63-2002", newline="\n", multiplier=0.5,
        lumens=1000.0)),
    "bilateral-c90-c270.ies": (C90_C270, ies_text(
        C90_C270, "C90-C270", version="IESNA:LM-63-1995", newline="\r\n", ballast=0.95,
        second=0.98, gamma_max=180.0)),
    "quadrant.ies": (QUADRANT, ies_text(QUADRANT, "quadrant", version="IESNA91",
                                        newline="\n", lumens=1200.0)),
    "asymmetric-full.ies": (ASYMMETRIC, ies_text(
        ASYMMETRIC, "none", version="IESNA:LM-63-2002", newline="\r\n", gamma_max=180.0)),
    "asymmetric-isym0.ldt": (ASYMMETRIC, ldt_text(
        ASYMMETRIC, 0, newline="\r\n", lamp_sets=((1, 1500.0),), name="asymmetric-isym0.ldt")),
    "c0-c180-isym2.ldt": (C0_C180, ldt_text(
        C0_C180, 2, newline="\n", lamp_sets=((2, 3000.0), (1, 1500.0)), conversion=1.0,
        name="c0-c180-isym2.ldt")),
    "c90-c270-isym3.ldt": (C90_C270, ldt_text(
        C90_C270, 3, newline="\r\n", lamp_sets=((1, 2000.0),), name="c90-c270-isym3.ldt")),
    "quadrant-isym4.ldt": (QUADRANT, ldt_text(
        QUADRANT, 4, newline="\n", lamp_sets=((-1, 800.0),), gamma_max=90.0,
        name="quadrant-isym4.ldt")),
}


def main() -> None:
    FIXTURE_DIR.mkdir(parents=True, exist_ok=True)
    for name, (_, text) in FIXTURES.items():
        (FIXTURE_DIR / name).write_bytes(text.encode("ascii"))
        print(f"wrote {FIXTURE_DIR / name}")


if __name__ == "__main__":
    main()
