"""The package works installed from a wheel, outside the checkout: the demo finds its
built-in campaigns, rigs and lab parameters as package data, not as source files."""

import os
import shutil
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
SOURCES = ("pyproject.toml", "setup.py", "README.md", "rig", "drivers", "sim", "campaigns",
           "fixtures")
"""What a wheel is built from (the package data's links point into campaigns/ and
fixtures/); copied first, so a build leaves nothing in the checkout and
two test runs at once do not share a build folder."""


ENV = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
"""The environment of the venv's processes: nothing of the checkout on their path (a
PYTHONPATH of the checkout, as a developer's pytest may run with, would import it instead)."""


def build_wheel(where: Path) -> Path:
    """The project's wheel, built in ``where`` from a copy of its sources."""
    source = where / "source"
    source.mkdir()
    for name in SOURCES:
        if (ROOT / name).is_dir():
            shutil.copytree(ROOT / name, source / name, symlinks=True,
                            ignore=shutil.ignore_patterns("__pycache__", "librigkernel.*"))
        else:
            shutil.copy2(ROOT / name, source / name)
    subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", str(source), "--no-deps",
                    "-w", str(where / "dist")], check=True, timeout=300)
    return next((where / "dist").glob("spectral_rig-*.whl"))


@pytest.fixture(scope="module")
def installed(tmp_path_factory, wheel):
    """A fresh venv outside the checkout with the wheel (tests/packaging/conftest.py)
    installed; its dependencies come from this interpreter's site-packages (a path line, so
    no editable install leaks in)."""
    where = tmp_path_factory.mktemp("wheel")
    venv = where / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True)
    python = venv / "bin" / "python"
    site = subprocess.run([python, "-c", "import sysconfig; print(sysconfig.get_paths()"
                           "['purelib'])"], capture_output=True, text=True, check=True)
    Path(site.stdout.strip(), "dependencies.pth").write_text(
        sysconfig.get_paths()["purelib"] + "\n")
    subprocess.run([sys.executable, "-m", "pip", "--python", str(python), "install", "-q",
                    "--no-deps", str(wheel)], check=True, timeout=300)
    return venv, where


def test_the_installed_package_is_the_wheel_not_the_checkout(installed):
    venv, where = installed
    done = subprocess.run([venv / "bin" / "python", "-c", "import rig; print(rig.__file__)"],
                          capture_output=True, text=True, cwd=where, env=ENV, check=True)
    assert Path(done.stdout.strip()).is_relative_to(venv)


DRAFT_DEMO = ("import sys\nimport rig.commands.demo as demo\n"
              "demo.RENDER_QUALITY = demo.PHOTO_QUALITY = 'draft'\n"
              "from rig.cli import main\nsys.exit(main(sys.argv[1:]))\n")
"""``rig`` with the demo's transports at draft quality: what this test asks of the wheel is
its package data (campaigns, rigs, lab parameters, scenes, meshes), which every quality
reads alike; tests/cli/test_bench_and_demo.py runs the demo itself."""


@pytest.mark.timeout(600)  # the whole demo in a child process (its own timeout: 600 s)
def test_the_quick_demo_runs_from_the_wheel(installed):
    venv, where = installed
    done = subprocess.run([venv / "bin" / "python", "-c", DRAFT_DEMO, "demo", "--quick",
                           "--out", "demo"],
                          capture_output=True, text=True, cwd=where, env=ENV, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    assert "VIRTUAL lab" in done.stdout and "81 patterns" in done.stdout
    assert (where / "demo" / "report" / "report.html").is_file()
    # and the wheel's console script starts
    version = subprocess.run([venv / "bin" / "rig", "--version"], capture_output=True,
                             text=True, cwd=where, env=ENV, timeout=120)
    assert version.returncode == 0 and "0.1.0" in version.stdout + version.stderr, version


def test_rig_answers_help_and_version_without_loading_the_commands(installed):
    venv, where = installed
    probe = ("import sys; from rig.cli import main; main(['--help'])")
    done = subprocess.run([venv / "bin" / "python", "-c", probe + "\n"], capture_output=True,
                          text=True, cwd=where, env=ENV)
    assert "demo" in done.stdout and "colour" in done.stdout
    loaded = subprocess.run(
        [venv / "bin" / "python", "-c",
         "import sys\nfrom rig.cli import build_parser\nbuild_parser(['--version'])\n"
         "print(sorted(m for m in ('numpy', 'pandas', 'serial', 'rig.commands.demo', "
         "'rig.store.store') if m in sys.modules))"],
        capture_output=True, text=True, cwd=where, env=ENV, check=True)
    assert loaded.stdout.strip() == "[]"


@pytest.mark.skipif(not (os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")),
                    reason="no C compiler: the wheel is built without the ray kernel")
def test_the_wheel_carries_the_built_ray_kernel_and_compiles_nothing(installed, wheel,
                                                                      tmp_path):
    venv, where = installed
    carried = set(zipfile.ZipFile(wheel).namelist())
    assert {"sim/render/librigkernel.so", "sim/render/librigkernel.json",
            "sim/render/kernel.c"} <= carried
    probe = "from sim.render.kernel import kernel_status\nprint(kernel_status())\n"
    (tmp_path / "tmp").mkdir()
    done = subprocess.run([venv / "bin" / "python", "-c", probe], capture_output=True,
                          text=True, cwd=where, check=True, timeout=300,
                          env={**ENV, "XDG_CACHE_HOME": str(tmp_path / "cache"),
                               "TMPDIR": str(tmp_path / "tmp"), "CC": "/bin/false"})
    status = done.stdout.strip()
    assert status.startswith("compiled kernel on Embree 4.") and str(venv) in status, status
    if shutil.which("readelf"):  # no search path of the build machine's for its libm
        library = next(venv.glob("lib/python*/site-packages/sim/render/librigkernel.so"))
        dynamic = subprocess.run(["readelf", "-d", library], capture_output=True, text=True,
                                 check=True).stdout
        assert "NEEDED" in dynamic and "RPATH" not in dynamic and "RUNPATH" not in dynamic
    # (matplotlib, imported on the way, may cache its fonts there)
    assert not (tmp_path / "cache" / "spectral-rig").exists()
    assert not list((tmp_path / "tmp").iterdir())
