"""The ray kernel loads only the library the package build made, and checked it first.

Each case runs in a child process as an unprivileged user (tests/unprivileged.py: CI runs as
root, whom no permission binds), on a copy of the ``sim`` package installed in the child's
own folder with its kernel built and recorded as ``setup.py`` does. A "planted" library is
one another user could write: its constructor leaves a file behind when it runs, so a test
sees whether it was ever opened.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from sim.render.kernel_files import library_name, write_record
from tests.unprivileged import child_folder, child_ids, dropping, give, python_as_child

ROOT = Path(__file__).resolve().parents[2]
COMPILER = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")

pytestmark = pytest.mark.skipif(not COMPILER or sys.platform != "linux",
                                reason="needs a C compiler, on Linux")

PLANTED_C = r"""
#include <stdio.h>
__attribute__((constructor)) static void planted(void) {
    FILE *f = fopen(MARKER, "w");
    if (f) { fputs("planted code ran\n", f); fclose(f); }
}
"""

PROBE = """
import os

import numpy as np
from sim.render import kernel as K
from sim.render.raytrace import RayTracer

print(K.kernel_status())
tracer = RayTracer(np.array([[[0, 0, 1], [1, 0, 1], [0, 1, 1]]], np.float32), 1)
prim = tracer.intersect(np.zeros((1, 3), np.float32), np.array([[0.2, 0.2, 1]], np.float32))[0]
print(tracer.executor, K.__file__, int(prim[0]))
print(os.geteuid())
"""


def compile_library(source: Path, out: Path, *flags: str) -> Path:
    subprocess.run([COMPILER, "-O2", "-shared", "-fPIC", "-o", str(out), str(source), *flags,
                    "-ldl", "-lm"], check=True, capture_output=True, timeout=120)
    return out


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    """A copy of the sim package with its kernel built and recorded (setup.py's result)."""
    where = tmp_path_factory.mktemp("kernel-trust")
    shutil.copytree(ROOT / "sim", where / "sim",
                    ignore=shutil.ignore_patterns("__pycache__", "librigkernel.*"))
    render = where / "sim" / "render"
    write_record(compile_library(render / "kernel.c", render / library_name()),
                 render / "kernel.c")
    return where / "sim"


@pytest.fixture
def child(built):
    """(folder, render, planted): the child's folder with the package copied to
    ``folder/site``, its ``sim/render``, and a planted library whose constructor writes
    ``folder/PLANTED-RAN``."""
    with child_folder() as folder:
        shutil.copytree(built, folder / "site" / "sim")
        planted_c = folder / "planted.c"
        planted_c.write_text(PLANTED_C)
        planted = compile_library(planted_c, folder / "planted.so",
                                  f'-DMARKER="{folder / "PLANTED-RAN"}"')
        give(folder)
        yield folder, folder / "site" / "sim" / "render", planted


def probe(folder: Path) -> tuple[str, str, str]:
    """(kernel status, executor and module path, PLANTED-RAN's text or "") in the child."""
    done = python_as_child(["-c", PROBE], folder, first_on_path=folder / "site")
    assert done.returncode == 0 and "Traceback" not in done.stderr, done.stderr
    status, traced, euid = done.stdout.splitlines()[:3]
    assert int(euid) == child_ids()[0] and (int(euid) != 0 or not dropping())
    assert traced.endswith(" 0"), traced  # either executor traces: the ray meets triangle 0
    marker = folder / "PLANTED-RAN"
    return status, traced, marker.read_text() if marker.exists() else ""


def test_the_copy_loads_the_kernel_it_built(child):
    folder, render, _ = child
    status, traced, ran = probe(folder)
    assert status.startswith("compiled kernel on Embree 4.") and str(render) in status
    assert traced.startswith(f"kernel {render / 'kernel.py'}") and not ran


def name_once_built(render: Path) -> str:
    """The name the run-time build of before gave its library: a hash of public inputs only
    (kernel.c, the compiler's version line, the Embree library's path), so anyone could
    plant a file under it."""
    from sim.render.kernel import embree_library

    version = subprocess.run([COMPILER, "--version"], capture_output=True, text=True,
                             timeout=30).stdout.splitlines()[:1]
    key = hashlib.sha256((render / "kernel.c").read_bytes()
                         + repr((version, str(embree_library()))).encode())
    return f"librigkernel-{key.hexdigest()[:16]}.so"


def test_libraries_planted_where_the_kernel_was_once_built_are_never_loaded(child):
    """The run-time build of before looked in the user's cache and in the shared temporary
    folder (spectral-rig-UID), and loaded what it found there under its name first."""
    folder, render, planted = child
    uid = child_ids()[0]
    for place in (folder / ".cache" / "spectral-rig" / "kernel",
                  folder / "tmp" / f"spectral-rig-{uid}", folder):
        place.mkdir(parents=True, exist_ok=True)
        for name in (name_once_built(render), "librigkernel.so"):
            shutil.copy(planted, place / name)
    give(folder)
    status, traced, ran = probe(folder)
    assert not ran, "a planted library's constructor ran"
    assert status.startswith("compiled kernel on Embree 4.") and str(render) in status


def _replace(render, planted):
    shutil.copy(planted, render / library_name())


def _truncate(render, planted):
    library = render / library_name()
    library.write_bytes(library.read_bytes()[:4096])


def _link(render, planted):
    (render / library_name()).unlink()
    (render / library_name()).symlink_to(planted)


def _group_writable_folder(render, planted):
    render.chmod(0o775)


def _others_may_write_the_library(render, planted):
    (render / library_name()).chmod(0o757)


def _foreign_folder(render, planted):
    give(render, uid=54321)  # neither the child nor root


def _edited_source(render, planted):
    with open(render / "kernel.c", "a") as source:
        source.write("/* edited since the build */\n")


def _no_record(render, planted):
    (render / "librigkernel.json").unlink()


@pytest.mark.parametrize("change,reason", [
    (_replace, "is not the one recorded"),
    (_truncate, "is not the one recorded"),
    (_link, "not a plain file or folder"),
    (_group_writable_folder, "writable by group or others (mode 0775)"),
    (_others_may_write_the_library, "writable by group or others (mode 0757)"),
    (_foreign_folder, "owned by uid 54321"),
    (_edited_source, "was built from another kernel.c"),
    (_no_record, "librigkernel.json: No such file"),
])
def test_a_library_that_fails_a_check_is_never_opened(child, change, reason):
    folder, render, planted = child
    if change is _foreign_folder and not dropping():
        pytest.skip("only root can give a folder to another user")
    change(render, planted)
    status, traced, ran = probe(folder)
    assert not ran, "a library that failed its checks was opened"
    assert status.startswith("embreex and numpy (no kernel: ") and reason in status, status
    assert traced.startswith("embreex ")


@pytest.mark.parametrize("recorded,reason", [
    ("planted", "undefined symbol: rig_bind"),  # the reproduction, now caught
    ("not a library", "OSError"),  # (a truncated ELF can crash dlopen: the hash comes first)
])
def test_a_recorded_library_that_does_not_load_falls_back_to_embreex(child, recorded, reason):
    """Any failure past the checks (a bad build recorded as good) leaves embreex, with why."""
    folder, render, planted = child
    library = render / library_name()
    if recorded == "planted":
        shutil.copy(planted, library)
    else:
        library.write_bytes(b"not a shared object\n" * 100)
    write_record(library, render / "kernel.c")
    give(folder)
    status, traced, ran = probe(folder)
    assert status.startswith("embreex and numpy (no kernel: ") and reason in status, status
    assert traced.startswith("embreex ")
    assert bool(ran) == (recorded == "planted")  # it passed the checks, so it was opened
