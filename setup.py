"""The ray kernel, built with the package (the rest of the build is in pyproject.toml).

``sim/render/kernel.c`` becomes ``sim/render/librigkernel.so`` (``.dylib`` on macOS): a plain
C shared object, loaded through ctypes (it uses no Python C API), that binds embreex's
Embree with dlopen when it is loaded. ``pip install``, ``pip wheel`` and the editable
install (``pip install -e``, which copies it beside the source) build it; so does
``python setup.py build_ext --inplace`` in a checkout. Beside it goes the record of its
SHA-256 and of kernel.c's, which sim.render.kernel checks before opening it. Without a C
compiler the build goes on without it, and the tracer uses embreex alone.
"""

import importlib.util
import sys
from pathlib import Path

from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext

HERE = Path(__file__).resolve().parent
SOURCE = Path("sim", "render", "kernel.c")
NAME = "sim.render.librigkernel"


def _kernel_files():
    """sim/render/kernel_files.py, by its path: the package's imports are not installed yet."""
    spec = importlib.util.spec_from_file_location("kernel_files",
                                                  HERE / "sim" / "render" / "kernel_files.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


FILES = _kernel_files()


class BuildKernel(build_ext):
    """build_ext for a ctypes library: its own file name (no Python ABI suffix) and the
    record of what was built beside it."""

    def get_ext_filename(self, fullname):
        # called with the full dotted name and with its last part alone (get_ext_fullpath)
        parts = fullname.split(".")
        if parts[-1] == FILES.STEM:
            return str(Path(*parts[:-1], FILES.library_name()))
        return super().get_ext_filename(fullname)

    def build_extension(self, ext):
        if ext.name != NAME:
            return super().build_extension(ext)
        # Python's link flags may carry a run-time search path (pyenv's: its lib folder on the
        # build machine), searched before the system's for libm; the kernel needs none, and
        # where the wheel lands that folder may be anyone's
        linker = self.compiler.linker_so
        self.compiler.linker_so = [arg for arg in linker
                                   if not arg.startswith(("-Wl,-rpath", "-Wl,-R"))]
        try:
            super().build_extension(ext)
        finally:
            self.compiler.linker_so = linker
        FILES.write_record(Path(self.get_ext_fullpath(ext.name)), HERE / SOURCE)

    def copy_extensions_to_source(self):
        super().copy_extensions_to_source()
        build_py = self.get_finalized_command("build_py")
        for ext in self.extensions:
            inplace, regular = self._get_inplace_equivalent(build_py, ext)
            record = Path(regular).with_name(FILES.RECORD)
            if ext.name == NAME and record.is_file():
                self.copy_file(str(record), str(Path(inplace).with_name(FILES.RECORD)))


kernel = Extension(
    # -O3 as before; -fno-wrapv undoes the -fwrapv of Python's own CFLAGS (the C is written
    # for, and was measured with, the usual signed-overflow rules)
    NAME, [str(SOURCE)], extra_compile_args=["-O3", "-fno-wrapv"],
    libraries=["dl", "m"] if sys.platform.startswith("linux") else ["m"],
    optional=True,  # no compiler: the package installs, and traces through embreex alone
)

setup(ext_modules=[kernel], cmdclass={"build_ext": BuildKernel})
