"""examples/paper.ipynb: it runs (executed here once, by nbclient, as CI runs it), and the copy in
the repository carries its outputs (figures included), small and naming no path of the machine
that made them."""

import base64
import json
import shutil

import pytest

from conftest import ROOT

NOTEBOOK = ROOT / "examples" / "paper.ipynb"


def code_cells(nb):
    return [c for c in nb["cells"] if c["cell_type"] == "code"]


def pngs(nb):
    return [
        base64.b64decode(o["data"]["image/png"])
        for c in code_cells(nb)
        for o in c.get("outputs", [])
        if "image/png" in o.get("data", {})
    ]


def joined(text):
    """A notebook's text: a string, or the list of its lines as the file keeps it."""
    return "".join(text) if isinstance(text, list) else text


def texts(nb):
    for c in code_cells(nb):
        for o in c.get("outputs", []):
            yield joined(o.get("text", "")) + joined(o.get("data", {}).get("text/plain", ""))


def test_the_committed_notebook_reads_with_its_outputs():
    nb = json.loads(NOTEBOOK.read_text())
    for c in code_cells(nb):
        assert c["execution_count"] is not None and c["outputs"], joined(c["source"])[:80]
        assert not any(o["output_type"] == "error" for o in c["outputs"])
    figures = pngs(nb)
    assert len(figures) >= 2
    # Modest figures: the notebook stays a small file in the repository.
    assert sum(map(len, figures)) < 400_000
    # Written from the repository's root with relative paths: no path of the machine it ran on.
    for text in texts(nb):
        assert str(ROOT) not in text and "/tmp/" not in text, text


def test_the_notebook_executes(tmp_path):
    nbformat = pytest.importorskip("nbformat")
    nbclient = pytest.importorskip("nbclient")
    copy = tmp_path / "paper.ipynb"
    shutil.copyfile(NOTEBOOK, copy)
    nb = nbformat.read(copy, as_version=4)
    # Started in examples/, as Jupyter starts it there.
    where = {"metadata": {"path": str(NOTEBOOK.parent)}}
    client = nbclient.NotebookClient(nb, timeout=600, kernel_name="python3", resources=where)
    client.execute()  # a cell that raises fails here, with its traceback
    assert len(pngs(nb)) >= 2
    assert any("checks hold" in t for t in texts(nb))
