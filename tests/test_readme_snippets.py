"""The README's "In a script" examples run as written (from the repository root)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def _script_blocks() -> list[str]:
    text = (REPO / "README.md").read_text(encoding="utf-8")
    section = text.split("\n## In a script\n", 1)[1].split("\n## ", 1)[0]
    return re.findall(r"```python\n(.*?)```", section, flags=re.S)


def test_the_readme_has_script_examples():
    assert len(_script_blocks()) >= 2


@pytest.mark.slow
@pytest.mark.parametrize("k", range(len(_script_blocks())))
def test_readme_script_example_runs(k, monkeypatch, capsys):
    monkeypatch.chdir(REPO)  # the examples name files as from the repository root
    exec(compile(_script_blocks()[k], f"README.md, In a script, example {k + 1}", "exec"), {})
    assert capsys.readouterr().out.strip()  # each example prints its result
