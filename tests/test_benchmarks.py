"""Tests of experiment/benchmarks.py (the table's structure) and experiments.ipynb (it runs)."""

import math
from pathlib import Path

import pytest

_REPO = Path(__file__).resolve().parent.parent


@pytest.mark.slow
def test_benchmark_table_has_a_finite_positive_ratio_for_every_measured_peer():
    from experiment import benchmarks

    rows = benchmarks.run(tiny=True)
    items = [r["item"] for r in rows]
    assert len(items) == len(set(items)) >= 10
    for r in rows:
        assert set(r) == {"item", "ours_us", "peer_us", "ratio", "target", "meets", "note"}
        assert math.isfinite(r["ours_us"]) and r["ours_us"] > 0
        if r["peer_us"] is None:  # a skipped peer, or a row with an absolute target
            assert r["ratio"] is None
            assert r["note"].startswith("skipped") == (r["meets"] is None)
        else:
            assert math.isfinite(r["ratio"]) and r["ratio"] > 0
            assert math.isclose(r["ratio"], r["peer_us"] / r["ours_us"], rel_tol=1e-12)
    assert len(benchmarks.format_table(rows).splitlines()) == len(rows) + 1


@pytest.mark.slow
def test_notebook_runs_in_quick_mode_without_a_cell_error():
    nbformat = pytest.importorskip("nbformat", reason="nbformat runs the notebook in the tests")
    nbclient = pytest.importorskip("nbclient", reason="nbclient runs the notebook in the tests")
    pytest.importorskip("ipykernel", reason="the notebook needs a real Jupyter kernel")
    nb = nbformat.read(_REPO / "experiments.ipynb", as_version=4)
    switch = next(c for c in nb.cells if c.cell_type == "code")
    assert "QUICK = False" in switch.source
    switch.source = switch.source.replace("QUICK = False", "QUICK = True", 1)
    client = nbclient.NotebookClient(nb, timeout=600, kernel_name="python3",
                                     resources={"metadata": {"path": str(_REPO)}})
    client.execute()  # raises CellExecutionError naming the cell on any error
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])]
    assert not [o for o in outputs if o.get("output_type") == "error"]
    assert sum("image/png" in o.get("data", {}) for o in outputs) >= 8

