import subprocess
import sys

import pytest

from rig.cli import main


@pytest.fixture
def rig(capsys):
    """Run ``rig ARGS`` in-process; return (exit status, stdout, stderr)."""

    def run(*args):
        status = main([str(a) for a in args])
        captured = capsys.readouterr()
        return status, captured.out, captured.err

    return run


@pytest.fixture
def rig_process():
    """Run the installed ``rig`` console script in a child process."""

    def run(*args, cwd=None):
        done = subprocess.run([sys.executable, "-m", "rig.cli", *map(str, args)],
                              capture_output=True, text=True, cwd=cwd, timeout=120)
        return done.returncode, done.stdout, done.stderr

    return run
