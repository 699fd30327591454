"""The README's examples are run here, so they cannot go stale (style rule 10)."""

import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
README = (ROOT / "README.md").read_text()


def shell_block_with(text: str) -> str:
    """The fenced ```sh block of the README that holds ``text``."""
    at = README.index(text)
    return README[README.rindex("```sh", 0, at): README.index("\n```", at)]


def test_rig_colour_example_prints_what_the_readme_shows(tmp_path):
    block = shell_block_with("$ rig colour")
    command = re.search(r"^\$ rig (colour .*)$", block, re.M).group(1).split()
    assert command[:2] == ["colour", "fixtures/spectra/rgby-channels-synthetic.csv"]
    out = tmp_path / "channels.csv"
    command[command.index("--out") + 1] = str(out)
    done = subprocess.run([sys.executable, "-m", "rig.cli", *command], cwd=ROOT,
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0
    for line in done.stderr.strip().splitlines():
        shown = line.replace(str(out), "channels.csv")
        assert shown in block, f"stderr line not in the README: {shown}"
    printed = [line[:90] for line in out.read_text().splitlines()[:3]]
    shown = block[block.index("| cut -c1-90\n") + len("| cut -c1-90\n"):].splitlines()[:3]
    assert printed == shown
