"""The analyses notebooks execute (at a tiny size) so they cannot rot."""

import os
from pathlib import Path

import pytest

from modrob_drake.cli import repo_root

NOTEBOOKS = sorted((repo_root() / "analyses").glob("*.ipynb"))


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_notebook_executes(path, monkeypatch, tmp_path):
    import nbclient
    import nbformat

    monkeypatch.setenv("MODROB_TINY", "1")
    monkeypatch.setenv("MPLBACKEND", "Agg")
    nb = nbformat.read(str(path), as_version=4)
    client = nbclient.NotebookClient(nb, timeout=600, kernel_name="python3",
                                     resources={"metadata": {"path": str(path.parent)}})
    client.execute()
    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])
              if o.get("output_type") == "error"]
    assert not errors
