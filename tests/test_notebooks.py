"""The notebooks: committed without outputs, and executed end to end (small configuration)."""

import importlib.util
import sys
from pathlib import Path

import pytest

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


@pytest.mark.slow
@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_notebook_runs_in_the_small_configuration(path):
    nb = nbformat.read(path, as_version=4)
    env = {"HMJAX_NOTEBOOK_SMALL": "1", "JAX_PLATFORMS": "cpu"}
    env["HMJAX_RESULTS"] = ""  # explore_results: make its own tiny run
    tools.execute(nb, timeout=600, env=env)
    errors = [o for c in nb.cells for o in c.get("outputs", []) if o.output_type == "error"]
    assert not errors
    shown = [o for c in nb.cells for o in c.get("outputs", []) if "data" in o]
    assert any("image/png" in o.data for o in shown), "no figure was drawn"
