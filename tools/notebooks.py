"""Strip, check and run the notebooks in notebooks/ (committed without outputs).

    python tools/notebooks.py strip [NOTEBOOK ...]     # remove outputs and execution counts
    python tools/notebooks.py check [NOTEBOOK ...]     # exit 1 if any has outputs
    python tools/notebooks.py run [--small] [--out DIR] [NOTEBOOK ...]

``run`` executes each notebook with a kernel of *this* Python (a kernel spec written to a
temporary folder, so a system-wide ``python3`` kernel can never be picked up), in the
``notebooks/`` folder as working directory, and writes the executed copy to ``--out``
(default ``outputs/notebooks``); the committed file is never touched. ``--small`` sets
``HMJAX_NOTEBOOK_SMALL=1`` (the CI configuration). A failing cell fails the run.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from contextlib import contextmanager
from pathlib import Path

import nbformat

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOK_DIR = ROOT / "notebooks"
KERNEL_NAME = "hmjax-venv"


def notebooks(paths=None) -> list[Path]:
    """The given notebooks, or every ``notebooks/*.ipynb``."""
    if paths:
        return [Path(p) for p in paths]
    return sorted(NOTEBOOK_DIR.glob("*.ipynb"))


def output_problems(nb) -> list[str]:
    """Code cells that carry outputs or an execution count (committed notebooks must not)."""
    problems = []
    for i, cell in enumerate(nb.cells):
        if cell.cell_type != "code":
            continue
        if cell.get("outputs"):
            problems.append(f"cell {i} has {len(cell.outputs)} output(s)")
        if cell.get("execution_count") is not None:
            problems.append(f"cell {i} has execution_count {cell.execution_count}")
        if "execution" in cell.get("metadata", {}):
            problems.append(f"cell {i} has execution timing metadata")
    return problems


def strip(nb):
    """Remove outputs, execution counts and execution metadata (in place); returns ``nb``."""
    for cell in nb.cells:
        if cell.cell_type == "code":
            cell.outputs = []
            cell.execution_count = None
        cell.get("metadata", {}).pop("execution", None)
    nb.metadata.pop("widgets", None)
    return nb


@contextmanager
def venv_kernel(python: str = sys.executable):
    """A kernel spec running ``python`` (``-m ipykernel_launcher``), in a temporary folder.

    Yields ``(kernel_name, kernel_spec_manager)`` for :class:`nbclient.NotebookClient`.
    """
    from jupyter_client.kernelspec import KernelSpecManager

    with tempfile.TemporaryDirectory(prefix="hmjax-kernels-") as tmp:
        spec_dir = Path(tmp) / KERNEL_NAME
        spec_dir.mkdir()
        spec = {
            "argv": [python, "-m", "ipykernel_launcher", "-f", "{connection_file}"],
            "display_name": f"hmjax ({python})",
            "language": "python",
        }
        (spec_dir / "kernel.json").write_text(json.dumps(spec))
        yield KERNEL_NAME, KernelSpecManager(kernel_dirs=[tmp])


def execute(nb, *, cwd: Path = NOTEBOOK_DIR, timeout: int = 900, env: dict | None = None):
    """Execute ``nb`` in place with :func:`venv_kernel`; raises on the first failing cell."""
    from jupyter_client.manager import KernelManager
    from nbclient import NotebookClient

    saved = dict(os.environ)
    os.environ.update(env or {})  # the kernel inherits this process's environment
    try:
        with venv_kernel() as (name, specs):
            km = KernelManager(kernel_name=name, kernel_spec_manager=specs)
            client = NotebookClient(
                nb,
                km=km,
                timeout=timeout,
                resources={"metadata": {"path": str(cwd)}},
            )
            client.execute()
    finally:
        os.environ.clear()
        os.environ.update(saved)
    return nb


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    for name in ("strip", "check"):
        p = sub.add_parser(name)
        p.add_argument("notebooks", nargs="*")
    p = sub.add_parser("run")
    p.add_argument("notebooks", nargs="*")
    p.add_argument("--small", action="store_true", help="the CI configuration")
    p.add_argument("--out", default=str(ROOT / "outputs" / "notebooks"))
    p.add_argument("--timeout", type=int, default=1800, help="seconds per cell")
    args = parser.parse_args(argv)
    paths = notebooks(args.notebooks)
    status = 0
    for path in paths:
        nb = nbformat.read(path, as_version=4)
        if args.command == "check":
            problems = output_problems(nb)
            for problem in problems:
                print(f"{path}: {problem} (run `make notebooks-strip`)")
            status |= bool(problems)
        elif args.command == "strip":
            if output_problems(nb) or "widgets" in nb.metadata:
                nbformat.validate(strip(nb))
                nbformat.write(nb, path)
                print(f"stripped {path}")
        else:
            env = {"HMJAX_NOTEBOOK_SMALL": "1" if args.small else "0"}
            tick = time.perf_counter()
            execute(nb, timeout=args.timeout, env=env)
            out = Path(args.out) / path.name
            out.parent.mkdir(parents=True, exist_ok=True)
            nbformat.write(nb, out)
            print(f"ran {path.name} in {time.perf_counter() - tick:.0f} s -> {out}")
    return status


if __name__ == "__main__":
    sys.exit(main())
