"""The notebooks run top to bottom and show their figures (library code leaves
matplotlib's backend alone; a cell ending in ``.plot(...)`` displays a figure)."""

from pathlib import Path

import nbclient
import nbformat
import pytest

NOTEBOOKS = sorted((Path(__file__).parent.parent / "notebooks").glob("*.ipynb"))


@pytest.mark.slow
@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_notebook_runs_and_shows_its_plots(path, tmp_path):
    nb = nbformat.read(path, as_version=4)
    nbclient.NotebookClient(nb, timeout=600, kernel_name="python3",
                            resources={"metadata": {"path": str(tmp_path)}}).execute()
    plotting = [c for c in nb.cells if c.cell_type == "code"
                and ".plot(" in c.source.rstrip().split("\n")[-1]]
    assert plotting, f"{path.name} has no plotting cell"
    for cell in plotting:
        kinds = {k for out in cell.outputs for k in out.get("data", {})}
        assert "image/png" in kinds, f"{path.name}: no figure from {cell.source!r}"


def test_library_plots_leave_matplotlib_global_state_alone():
    """No backend switch, no rcParams change, no figure left registered with pyplot."""
    import subprocess
    import sys

    code = (
        "import matplotlib, copy\n"
        "matplotlib.use('svg')\n"
        "before = copy.deepcopy(dict(matplotlib.rcParams))\n"
        "import anchorsim, anchorsim.envelope, anchorsim.optimization, anchorsim.plots\n"
        "import anchorsim.model.plotting, anchorsim.trajectories.plotting as tp\n"
        "from anchorsim.trajectories import load_plan\n"
        "fig = tp.plot_plan(load_plan('paper'), rate_hz=50)\n"
        "fig.savefig(__import__('io').BytesIO(), format='png')\n"
        "import matplotlib.pyplot as plt\n"
        "assert matplotlib.get_backend() == 'svg', matplotlib.get_backend()\n"
        "assert dict(matplotlib.rcParams) == before\n"
        "assert plt.get_fignums() == [], plt.get_fignums()\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)
