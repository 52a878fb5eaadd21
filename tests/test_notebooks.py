from pathlib import Path

import pytest

NOTEBOOKS = sorted((Path(__file__).parent.parent / "notebooks").glob("*.ipynb"))


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.name for p in NOTEBOOKS])
def test_notebook_executes(path, tmp_path):
    nbformat = pytest.importorskip("nbformat")
    nbclient = pytest.importorskip("nbclient")
    nb = nbformat.read(path, as_version=4)
    client = nbclient.NotebookClient(nb, timeout=600, kernel_name="python3",
                                     resources={"metadata": {"path": str(tmp_path)}})
    client.execute()
    outputs = "".join(o.get("text", "") for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", []))
    if path.name == "paper_figures.ipynb":
        # Fig. 15 at the paper's stated point (Tc = 5.4 N m, 1500 rpm, k_bxy = 1.5 k0), and the
        # swing's one-way coupling: X is the same, bit for bit, with a uniform load.
        assert "F_M = 0.0089053, omega = 0.13463, Kbxy = 1.5" in outputs
        assert "max |X(nonuniform) - X(uniform)| = 0.0" in outputs
        return
    assert "grad" in outputs and "finite differences" in outputs
    # The gradient through 150 periods of RK4 agrees with finite differences.
    line = next(line for line in outputs.splitlines() if line.startswith("dX/dF_e"))
    g, fd = (float(part.split()[-1]) for part in line.split(":")[1].split(","))
    assert abs(g - fd) <= 1e-4 * max(1.0, abs(fd))
