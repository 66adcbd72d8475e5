"""The analyses notebooks: committed executed (each under 1 MB, its data named at the top), and
executed again here at a tiny size on a copy, so they cannot rot and the committed outputs stay."""

import json
import re

import pytest

from modrob_drake.cli import repo_root

NOTEBOOKS = sorted((repo_root() / "analyses").glob("*.ipynb"))


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_notebook_executes(path, monkeypatch, tmp_path):
    import nbclient
    import nbformat

    monkeypatch.setenv("MODROB_TINY", "1")
    monkeypatch.delenv("MODROB_FULL", raising=False)
    monkeypatch.setenv("MPLBACKEND", "Agg")
    committed = path.read_bytes()
    copy = tmp_path / path.name
    copy.write_bytes(committed)
    nb = nbformat.read(str(copy), as_version=4)
    for cell in nb.cells:  # start from no outputs: what is checked below is this run's
        if cell.cell_type == "code":
            cell.outputs = []
    client = nbclient.NotebookClient(nb, timeout=600, kernel_name="python3",
                                     resources={"metadata": {"path": str(path.parent)}})
    client.execute()
    nbformat.write(nb, str(copy))
    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])
              if o.get("output_type") == "error"]
    assert not errors
    assert any(c.get("outputs") for c in nb.cells if c.cell_type == "code")
    assert path.read_bytes() == committed  # the committed outputs are not overwritten


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_committed_notebook_holds_its_outputs(path):
    assert path.stat().st_size < 1_000_000
    nb = json.loads(path.read_text(encoding="utf-8"))
    first = "".join(nb["cells"][0]["source"])
    assert first.startswith("**Data of the outputs shown**") and "full data" in first
    code = [c for c in nb["cells"] if c["cell_type"] == "code"]
    outputs = [o for c in code for o in c["outputs"]]
    assert not [o for o in outputs if o["output_type"] == "error"]
    assert any("image/png" in o.get("data", {}) for o in outputs)  # a figure
    assert all(c["execution_count"] is not None for c in code)
    # Paths inside the repository are shown relative to it: an absolute one would name
    # the machine that executed the notebook (``/work/main/analyses/...``).
    texts = ["".join(o.get("text", "")) + "".join(o.get("data", {}).get("text/plain", ""))
             for o in outputs]
    absolute = r"/[\w.+-]+/(?:analyses|out)/\S*"
    assert not [m.group(0) for t in texts for m in re.finditer(absolute, t)]
