"""Every notebook in notebooks/ runs from top to bottom without error (short settings).

Each notebook is executed in a fresh kernel of this interpreter with ``DRAKE_HOOP_QUICK=1``, its
working directory in an empty temporary folder and ``DRAKE_HOOP_OUT`` in another: it writes into
its ``OUT`` (``$DRAKE_HOOP_OUT/notebooks``) only, neither into its working directory nor into the
repository.
"""

from __future__ import annotations

import pathlib

import pytest

nbformat = pytest.importorskip("nbformat", reason="nbformat is in the dev extra: pip install -e '.[dev]'")
nbclient = pytest.importorskip("nbclient", reason="nbclient is in the dev extra: pip install -e '.[dev]'")

ROOT = pathlib.Path(__file__).resolve().parent.parent
NOTEBOOK_DIR = ROOT / "notebooks"
NOTEBOOKS = sorted(NOTEBOOK_DIR.glob("*.ipynb"))
#: Seconds one cell may take under the short settings before the run counts as hung.
CELL_TIMEOUT = 300


def test_the_notebooks_are_there():
    names = {path.name for path in NOTEBOOKS}
    assert "hoop.ipynb" in names, f"notebooks/ holds {sorted(names)}"


def _tree(*folders) -> dict:
    """Every file under ``folders`` with its modification time."""
    return {p: p.stat().st_mtime_ns for f in folders for p in f.rglob("*") if p.is_file()}


@pytest.mark.slow
@pytest.mark.parametrize("path", NOTEBOOKS, ids=[path.stem for path in NOTEBOOKS])
def test_notebook_runs_without_error(path, tmp_path, monkeypatch):
    # The kernel inherits this process's environment.
    monkeypatch.setenv("DRAKE_HOOP_QUICK", "1")
    monkeypatch.setenv("MPLBACKEND", "Agg")
    cwd, out = tmp_path / "cwd", tmp_path / "out"
    cwd.mkdir()
    monkeypatch.setenv("DRAKE_HOOP_OUT", str(out))
    repository = _tree(ROOT / "notebooks", ROOT / "docs", ROOT / "diagrams")
    notebook = nbformat.read(path, as_version=4)
    client = nbclient.NotebookClient(
        notebook, timeout=CELL_TIMEOUT, kernel_name="python3",  # jupyter_client maps it to sys.executable
        resources={"metadata": {"path": str(cwd)}})
    try:
        client.execute()
    except nbclient.exceptions.CellExecutionError as err:
        pytest.fail(f"{path.name} failed:\n{err}")
    code_cells = [cell for cell in notebook.cells if cell.cell_type == "code"]
    assert code_cells, f"{path.name} has no code"
    errors = [out for cell in code_cells for out in cell.get("outputs", [])
              if out.get("output_type") == "error"]
    assert not errors, f"{path.name}: {errors[0].get('ename')}: {errors[0].get('evalue')}"
    assert all(cell.get("execution_count") for cell in code_cells), "a code cell did not run"
    assert not list(cwd.rglob("*")), f"{path.name} wrote into its working directory"
    assert _tree(ROOT / "notebooks", ROOT / "docs", ROOT / "diagrams") == repository
    written = {p.parent for p in out.rglob("*") if p.is_file()}
    assert written <= {out / "notebooks"}, written
