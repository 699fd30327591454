"""The core install alone (no extra) runs a lab PC's work: a campaign on the virtual lab, the
simulation and the tolerance report; a command that needs an extra says which, in one line.

The wheel goes into a fresh venv outside the checkout; its packages are this interpreter's
core dependencies and theirs (pyproject.toml's ``dependencies``, followed through each
package's metadata), linked into a folder of their own, so no extra's package (embreex,
trimesh, OpenEXR, rawpy, tifffile, psycopg) can be imported there."""

import importlib.metadata as metadata
import os
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest
from packaging.requirements import Requirement

from rig.errors import EXTRAS
from tests.packaging.test_wheel import ROOT


def core_distributions() -> dict[str, metadata.Distribution]:
    """The installed distributions the core needs: its requirements and theirs (no extras)."""
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    wanted, found = [Requirement(r) for r in project["dependencies"]], {}
    while wanted:
        requirement = wanted.pop()
        name = re.sub(r"[-_.]+", "-", requirement.name).lower()
        if name in found or (requirement.marker and not requirement.marker.evaluate(
                {"extra": ""})):
            continue
        found[name] = distribution = metadata.distribution(requirement.name)
        wanted += [Requirement(r) for r in distribution.requires or []]
    return found


def link_core_site(site: Path) -> None:
    """Link each core distribution's top-level files (packages, modules, their .libs folders
    and dist-info) from this interpreter's site-packages into ``site``."""
    site.mkdir()
    for distribution in core_distributions().values():
        base = Path(distribution.locate_file(""))
        tops = {Path(f).parts[0] for f in distribution.files or [] if ".." not in Path(f).parts}
        for top in tops:
            if (base / top).exists() and not (site / top).exists():
                (site / top).symlink_to(base / top)


@pytest.fixture(scope="module")
def core(tmp_path_factory, wheel):
    where = tmp_path_factory.mktemp("core")
    link_core_site(where / "site")
    venv = where / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True)
    python = venv / "bin" / "python"
    purelib = subprocess.run([python, "-c", "import sysconfig; print(sysconfig.get_paths()"
                              "['purelib'])"], capture_output=True, text=True, check=True)
    Path(purelib.stdout.strip(), "core.pth").write_text(f"{where / 'site'}\n")
    subprocess.run([sys.executable, "-m", "pip", "--python", str(python), "install", "-q",
                    "--no-deps", str(wheel)], check=True, timeout=300)
    return venv, where


ENV = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
"""The environment of the venv's processes: nothing of the checkout on their path."""


def rig(core, *argv, timeout=300):
    venv, where = core
    return subprocess.run([venv / "bin" / "rig", *map(str, argv)], capture_output=True,
                          text=True, cwd=where, env=ENV, timeout=timeout)


def test_no_extras_package_is_importable_in_the_core_venv(core):
    venv, where = core
    probe = ("import importlib.util, rig\n"
             f"print(rig.__file__)\nfor name in {sorted(EXTRAS)!r}:\n"
             "    print(name, importlib.util.find_spec(name) is not None)\n")
    done = subprocess.run([venv / "bin" / "python", "-c", probe], capture_output=True,
                          text=True, cwd=where, env=ENV, check=True)
    lines = done.stdout.splitlines()
    assert Path(lines[0]).is_relative_to(venv)
    # pillow comes with matplotlib (a core package), so it is there; the others are not
    assert sorted(lines[1:]) == sorted(f"{name} {name == 'PIL'}" for name in EXTRAS)


def test_the_core_runs_a_campaign_the_simulation_and_the_report(core):
    venv, where = core
    db = where / "lab.sqlite"
    for campaign in ("characterize-quick", "quick"):
        done = rig(core, "run", campaign, "--db", db)
        assert done.returncode == 0 and "completed" in done.stdout, done.stderr[-2000:]
    done = rig(core, "simulate", "--db", db, "--run", 2, "--characterization", 1)
    assert done.returncode == 0 and "simulated XYZ of 81 steps" in done.stdout, done.stderr
    done = rig(core, "report", "--db", db, "--run", 2, "--characterization", 1,
               "--out", where / "report")
    assert done.returncode == 0, done.stderr[-2000:]
    assert (where / "report" / "report.html").is_file()
    assert (where / "report" / "summary.json").is_file()


def test_a_command_that_needs_an_extra_names_it_in_one_line(core):
    venv, where = core
    scene = ROOT / "fixtures" / "scenes" / "cornell-box.toml"
    needs = {
        "render": ["render", scene, "--pattern", "R=100,G=100,B=100,Y=100",
                   "--out", where / "x.png"],
        "postgres": ["runs", "--db", "postgresql://rig@localhost:1/nothing"],
    }
    for extra, argv in needs.items():
        done = rig(core, *argv)
        line = done.stderr.strip()
        assert done.returncode == 1 and "\n" not in line, done.stderr[-2000:]
        assert line.startswith(f"rig {argv[0]}: error: this needs the [{extra}] extra")
        assert line.endswith(f"pip install 'spectral-rig[{extra}]'")


def test_the_demo_asks_for_its_extras_before_it_measures(core):
    venv, where = core
    done = rig(core, "demo", "--quick", "--out", where / "demo")
    assert done.returncode == 1 and "this needs the [render] extra" in done.stderr
    assert "characterisation" not in done.stdout and not (where / "demo").exists()
