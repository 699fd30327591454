"""The Python example of docs/storage.md runs and prints what the text says."""

import contextlib
import io
import re
import shutil
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_storage_example_runs(tmp_path, monkeypatch):
    text = (ROOT / "docs" / "storage.md").read_text()
    (code,) = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    (expected,) = re.findall(r"prints `([^`]*)`", text)
    shutil.copytree(ROOT / "campaigns", tmp_path / "campaigns")
    out = io.StringIO()
    monkeypatch.chdir(tmp_path)
    with contextlib.redirect_stdout(out):
        exec(compile(code, "docs/storage.md", "exec"), {})
    assert out.getvalue().strip() == expected
    assert (tmp_path / "lab.sqlite").exists()
