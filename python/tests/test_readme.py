"""The README's Python example runs as written (from a fresh directory)."""

from __future__ import annotations

import os
import re
from pathlib import Path

import pytest

from conftest import ROOT


def readme_example() -> str:
    text = (ROOT / "README.md").read_text()
    section = text.split("\n## Python\n", 1)[1]
    m = re.search(r"```python\n(.*?)```", section, re.S)
    assert m, "the README's Python section has no python block"
    return m.group(1)


def test_readme_example_runs(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    code = readme_example()
    exec(compile(code, "README.md", "exec"), {"__name__": "__readme__"})
    assert (tmp_path / "cornell.png").stat().st_size > 0
    assert (tmp_path / "lit.ply").stat().st_size > 0
    assert sorted(os.listdir(tmp_path)) == ["cornell.png", "lit.ply"]
