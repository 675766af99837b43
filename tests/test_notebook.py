"""notebooks/skeleton_fitting.ipynb runs headless, on a small synthetic trial and on OpenSim's subject01.

The notebook's ``parameters`` cell is replaced by each case's settings and every cell is executed by
nbclient in a fresh kernel; any failing cell (including the notebook's own final checks) fails the test.
"""

from __future__ import annotations

from pathlib import Path

import nbclient  # dev dependencies (pip install -e '.[dev]'), installed by the test command
import nbformat
import pytest

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOK = ROOT / "notebooks" / "skeleton_fitting.ipynb"
OPENSIM = ROOT / "tests" / "data" / "opensim"

CASES = {
    "synthetic-small": {"TRIAL": "synthetic", "ROM_SECONDS": 20.0, "N_FRAMES": 15, "SEED": 3},
    "opensim-subject01": {"TRIAL": str(OPENSIM / "subject01_static.trc"),
                          "FIT_TRIAL": str(OPENSIM / "subject01_walk1.trc"), "MARKERSET": "gait2354",
                          "OPENSIM_MODEL": str(OPENSIM / "subject01_simbody.osim")},
}


def _with_parameters(nb, params: dict):
    cells = [c for c in nb.cells if "parameters" in c.get("metadata", {}).get("tags", [])]
    assert len(cells) == 1, "the notebook needs exactly one cell tagged 'parameters'"
    cells[0].source += "\n# --- set by tests/test_notebook.py\n" + "\n".join(f"{k} = {v!r}" for k, v in params.items())
    return nb


@pytest.mark.slow
@pytest.mark.parametrize("case", list(CASES))
def test_notebook_runs(case, tmp_path):
    nb = nbformat.read(NOTEBOOK, as_version=4)
    _with_parameters(nb, CASES[case])
    client = nbclient.NotebookClient(nb, timeout=300, kernel_name="python3",
                                     resources={"metadata": {"path": str(tmp_path)}})
    client.execute()
    outputs = "".join(o.get("text", "") for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", []))
    assert "fit RMS: calibrated" in outputs or case == "synthetic-small" and "calibrated in" in outputs
    assert (tmp_path / "skeleton_fitting_out" / "subject.json").exists()


def test_notebook_has_a_parameters_cell_and_no_stored_outputs():
    nb = nbformat.read(NOTEBOOK, as_version=4)
    nbformat.validate(nb)
    _with_parameters(nb, {})
    assert all(not c.get("outputs") for c in nb.cells if c.cell_type == "code"), "commit the notebook without outputs"
