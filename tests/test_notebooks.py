"""The notebooks: committed without outputs, and executed (a small result set, the small
configuration) with assertions on what they show and compute."""

import importlib.util
import json
import re
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from hmjax.protocol import results, stats, tables
from hmjax.protocol.config import CONDITIONS

nbformat = pytest.importorskip("nbformat")

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOKS = sorted((ROOT / "notebooks").glob("*.ipynb"))


def _tools():
    spec = importlib.util.spec_from_file_location(
        "hmjax_notebook_tools", ROOT / "tools" / "notebooks.py"
    )
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


tools = _tools()


def test_the_notebooks_are_there():
    names = {p.name for p in NOTEBOOKS}
    assert {"differentiable_jdbn.ipynb", "explore_results.ipynb"} <= names


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_committed_notebook_is_valid_and_has_no_outputs(path):
    nb = nbformat.read(path, as_version=4)
    nbformat.validate(nb)
    problems = tools.output_problems(nb)
    assert not problems, f"{path.name}: {problems}; run `make notebooks-strip`"
    code = [c for c in nb.cells if c.cell_type == "code"]
    assert "parameters" in code[0].metadata.get("tags", []), "first code cell: parameters"
    assert "HMJAX_NOTEBOOK_SMALL" in code[0].source


def test_output_check_and_strip_agree():
    nb = nbformat.read(NOTEBOOKS[0], as_version=4)
    cell = next(c for c in nb.cells if c.cell_type == "code")
    cell.outputs = [nbformat.v4.new_output("stream", name="stdout", text="hi\n")]
    cell.execution_count = 3
    assert len(tools.output_problems(nb)) == 2
    assert tools.output_problems(tools.strip(nb)) == []


def test_the_kernel_is_this_python(tmp_path):
    """Notebooks run on the interpreter running the tests (the venv), never a system one."""
    nb = nbformat.v4.new_notebook(
        cells=[nbformat.v4.new_code_cell("import sys, hmjax\nprint(sys.executable)")]
    )
    tools.execute(nb, cwd=tmp_path, timeout=120)
    assert nb.cells[0].outputs[0].text.strip() == sys.executable


def test_a_failing_cell_fails_the_run(tmp_path):
    from nbclient.exceptions import CellExecutionError

    nb = nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell("raise ValueError('boom')")])
    with pytest.raises(CellExecutionError, match="boom"):
        tools.execute(nb, cwd=tmp_path, timeout=120)


def _notebook(name):
    return nbformat.read(ROOT / "notebooks" / name, as_version=4)


def _outputs(nb, kind):
    """Every ``kind`` output (a MIME type, or ``stream``) of the executed notebook, in order."""
    found = []
    for cell in nb.cells:
        for out in cell.get("outputs", []):
            if kind == "stream" and out.output_type == "stream":
                found.append(out.text)
            elif kind in out.get("data", {}):
                found.append(out.data[kind])
    return found


def _result_set(root, rng):
    """A small result set as the apps write it (parts + merged file): two CV folds of the
    five conditions, fold and utterance rows, and a 2 x 2 validation grid whose best cell is
    K = 4 after 2 iterations for every family."""
    metrics = [m for m, _ in tables.COLUMNS] + ["cca_ref_turn", "cca_ref_turn_mismatched"]
    metrics += [f"{m}_mismatched" for m, _ in tables.COLUMNS if m.startswith("cca")]
    for fold in (0, 1):
        rows = []
        for c in CONDITIONS:
            base = dict(condition=c, fold=fold, num_states=4, iteration=2, corpus="simulated")
            rows += [dict(base, metric=m, value=rng.uniform(0.1, 0.9)) for m in metrics]
            for u in range(6):
                for voice in ("",) if c == "M1" else ("voice-a", "voice-b"):
                    for m in ("cca_sh_turn", "cca_h_turn"):
                        rows.append(
                            dict(base, metric=m, value=rng.uniform(0.1, 0.9), level="utterance",
                                 utterance=f"f{fold}u{u}", voice=voice)
                        )  # fmt: skip
        frame = pd.DataFrame(rows)
        results.write_part(frame, root / "results", stage="cv", job=f"cv{fold}", config_hash="h")
    rows = []
    for c in ("M1", "C2", "C3-1", "C3-2"):
        for k in (3, 4):
            for it in (1, 2):
                good = (k, it) == (4, 2)
                for m, v in (("cca_sh_turn", 0.8), ("cca_sh_global", 0.7), ("kld", 0.1)):
                    value = v if good else (v / 2 if m != "kld" else 2.0) + rng.uniform(0, 0.01)
                    rows.append(
                        dict(condition=c, fold=-1, split="validation", num_states=k,
                             iteration=it, metric=m, value=value, corpus="simulated")
                    )  # fmt: skip
    results.write_part(
        pd.DataFrame(rows), root / "results", stage="grid", job="grid", config_hash="g"
    )
    return results.collect(root / "results", root / "results.parquet")


@pytest.mark.slow
def test_explore_results_shows_the_tables_of_a_result_set(tmp_path, rng):
    rows = _result_set(tmp_path, rng)
    nb = _notebook("explore_results.ipynb")
    tools.execute(nb, timeout=300, env={"HMJAX_RESULTS": str(tmp_path), "JAX_PLATFORMS": "cpu"})
    cv = rows[rows.stage == "cv"]
    markdown = _outputs(nb, "text/markdown")
    assert tables.table1(cv, "simulated") in markdown  # Table 1 as the apps render it
    assert tables.utterance_table(cv) in markdown
    text = "\n".join(_outputs(nb, "stream"))
    assert f"{len(rows)} rows from {tmp_path}; corpus: simulated (SIMULATED data)" in text
    p = stats.paired_tests(cv[cv.level == "fold"], "cca_h_turn")
    assert str({c: round(v, 4) for c, v in p.items()}) in text
    # The grid's selection (every family's best cell) and Figure 2 were drawn.
    plain = "\n".join(_outputs(nb, "text/plain"))
    for c in ("M1", "C1", "C2", "C3-1", "C3-2"):
        assert re.search(rf"^{re.escape(c)}\s+4\s+2$", plain, re.M), c
    assert len(_outputs(nb, "image/png")) >= 3  # per-utterance box plot, grid lines, Figure 2


@pytest.mark.slow
def test_explore_results_without_results_runs_the_tiny_reproduction():
    nb = _notebook("explore_results.ipynb")
    tools.execute(nb, timeout=600, env={"HMJAX_RESULTS": "", "HMJAX_NOTEBOOK_SMALL": "1"})
    table = next(m for m in _outputs(nb, "text/markdown") if m.startswith("# Table 1"))
    assert "SIMULATED data, not IEMOCAP" in table
    for c in ("| M1 | 4 | 2 |", "| C1 | 4 | 2 |", "| C2 | 4 | 2 |", "| C3-1 | 4 | 2 |"):
        assert c in table  # the tiny run's K and iterations (conditions.*)
    assert "| C3-2 | 4 | 1 |" in table


PROBE = """
import json
first = results[results.fold == FOLDS[0]]
print("PROBE" + json.dumps({
    "rows": first[["test_speech", "model"]].values.tolist(),
    "values": first.drop(columns=["fold", "test_speech", "model"]).to_numpy().tolist(),
    "em_loglik": [float(x) for x in em_loglik],
    "conditional": {n: [float(i.objectives[0]), float(i.objectives[-1])]
                    for n, i in curves[FOLDS[0]].items()},
    "round_trip": max(float(np.max(np.abs(np.asarray(a) - np.asarray(b))))
                      for a, b in zip(init, back)),
}))
"""


@pytest.mark.slow
def test_differentiable_jdbn_runs_and_its_numbers_hold(tmp_path):
    nb = _notebook("differentiable_jdbn.ipynb")
    nb.cells.append(nbformat.v4.new_code_cell(PROBE))  # reads the notebook's own variables
    env = {"HMJAX_NOTEBOOK_SMALL": "1", "JAX_PLATFORMS": "cpu", "HMJAX_DATA_DIR": str(tmp_path)}
    tools.execute(nb, timeout=600, env=env)
    probe = next(t for t in _outputs(nb, "stream") if t.startswith("PROBE"))
    got = json.loads(probe[len("PROBE") :])
    assert got["rows"] == [
        ["natural", "M1 (EM)"],
        ["natural", "M1-cond"],
        ["synthetic", "C1 (EM)"],
        ["synthetic", "M1-cond"],
        ["synthetic", "C1-cond"],
        ["synthetic", "C3-1 (MAP)"],
    ]
    assert np.isfinite(got["values"]).all()
    em = np.array(got["em_loglik"])
    assert (np.diff(em) >= -1e-4).all(), em  # EM never lowers the likelihood
    for name, (start, end) in got["conditional"].items():
        assert end > start, name  # Adam raised the training log p(h | s)
    assert got["round_trip"] < 1e-4
    conclusion = _outputs(nb, "text/markdown")[-1]
    assert conclusion.startswith("**Data:**") and "SIMULATED" in conclusion
    assert len(_outputs(nb, "image/png")) >= 2
