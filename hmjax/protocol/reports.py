"""A run's report: merge its parts, write ``table1.md``, ``report.md`` and the figures
(:func:`render`, also ``experiments/collect.py``; :func:`report`, ``hmjax report``)."""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from hmjax.protocol import results as results_io
from hmjax.protocol.figures import figure2, histogram_figure, metric_figure, trajectory_figure
from hmjax.protocol.jobs import SWEEP_KEY, InputError, Job
from hmjax.protocol.select import select_from_grid
from hmjax.protocol.stats import conclusions_text
from hmjax.protocol.tables import synthesis_table, table1, utterance_table, variants_table

__all__ = ["render", "report", "write_report"]


def render(job: Job, examples=None, *, quiet: bool = False) -> str | None:
    """Merge parts of this configuration; write ``table1.md``, ``report.md`` and
    ``figures/*.png``.

    Returns the Table 1 text (``None`` when there are no CV rows yet).
    """
    out = Path(job.output_dir)
    rows, problems = results_io.read_parts(job.results_dir)
    for name, reason in problems:
        print(f"results: {name}: {reason}")
    if rows.empty:
        return None
    results_io.collect(job.results_dir, out / "results.parquet")
    cv = rows[(rows.stage == "cv") & (rows.config_hash == job.config_hash())]
    grid = rows[(rows.stage == "grid") & (rows.config_hash == job.config_hash(drop=(SWEEP_KEY,)))]
    corpus = ", ".join(sorted(set(rows.corpus)))
    chosen = None
    if not grid.empty:
        chosen = (
            select_from_grid(grid[grid.split == "validation"])
            if job.model.select == "grid"
            else job.conditions.choices()
        )
        val = grid[grid.split == "validation"]
        figure2(
            val if not val.empty else grid,
            out / "figures" / "figure2.png",
            corpus=corpus,
            chosen=chosen,
        )
    note = ""
    if chosen and job.model.select == "grid":
        note = (
            "\nSelected on the validation grid: "
            + ", ".join(f"{c} K={k} iter={i}" for c, (k, i) in chosen.items())
            + "\n"
        )
    text = write_report(cv, out, examples, corpus=corpus, note=note, with_grid=not grid.empty)
    if text is not None and not quiet:
        print(text)
    return text


def write_report(
    cv: pd.DataFrame,
    out: str | Path,
    examples=None,
    *,
    corpus: str = "",
    note: str = "",
    with_grid: bool = False,
) -> str | None:
    """``OUT/table1.md`` (Table 1 and 1b with the baselines, the computed conclusions, the
    synthesis methods, the per-utterance tests), its figures, and ``OUT/report.md``, the
    one page that shows them all. Returns the Table 1 text (``None`` without CV rows)."""
    if cv.empty:
        return None
    out = Path(out)
    figures = out / "figures"
    text = (
        table1(cv, corpus) + conclusions_text(cv) + synthesis_table(cv) + utterance_table(cv) + note
    )
    (out / "table1.md").write_text(text)
    pictures = [
        ("Metrics over seeds x folds", metric_figure(cv, figures / "metrics.png", corpus=corpus)),
        (
            "Speed and acceleration histograms",
            histogram_figure(cv, figures / "histograms.png", corpus=corpus),
        ),
    ]
    if examples is not None:
        path = trajectory_figure(examples.conditions, figures / "trajectories.png", corpus=corpus)
        pictures.append(("Example trajectories: conditions and baselines", path))
        if examples.synthesis:
            path = trajectory_figure(
                examples.synthesis,
                figures / "synthesis.png",
                corpus=corpus,
                title="One utterance under every synthesis method",
                order=list(examples.synthesis),
            )
            pictures.append(("Synthesis methods", path))
    if with_grid:
        pictures.append(("Figure 2: validation grid", figures / "figure2.png"))
    page = (
        text
        + "\n## Figures\n\n"
        + "".join(f"### {title}\n\n![{title}](figures/{Path(p).name})\n\n" for title, p in pictures)
    )
    (out / "report.md").write_text(page)
    return text


def report(output_dir: str | Path, config_hash: str | None = None, *, variants=False) -> Path:
    """``hmjax report OUT``: rewrite ``OUT/report.md``, ``table1.md`` and the figures from
    the parts in ``OUT/results`` (of ``config_hash``; default the configuration with the
    most CV rows). Example trajectories need the run itself, so they are kept as they are.
    With ``variants``, write ``OUT/variants.md`` instead: the paper's orderings under every
    configuration found (:func:`hmjax.protocol.tables.variants_table`).

    Raises:
        InputError: no CV rows (of that configuration) under ``OUT/results``.
    """
    out = Path(output_dir)
    rows, problems = results_io.read_parts(out / "results")
    for name, reason in problems:
        print(f"results: {name}: {reason}")
    cv = rows[rows.stage == "cv"] if not rows.empty else rows
    if cv.empty:
        raise InputError(f"{out / 'results'}: no CV result parts")
    if variants:
        configs = results_io.part_configs(out / "results", "cv")
        path = out / "variants.md"
        path.write_text(variants_table(cv, configs))
        return path
    hashes = cv.config_hash.value_counts()
    chosen = config_hash or str(hashes.index[0])
    if chosen not in hashes:
        raise InputError(f"config hash {chosen} not in {sorted(hashes.index)}")
    if len(hashes) > 1:
        others = ", ".join(h for h in hashes.index if h != chosen)
        print(f"report: config {chosen} (others: {others}; --variants compares them)")
    cv = cv[cv.config_hash == chosen]
    grid = (out / "figures" / "figure2.png").is_file()
    write_report(cv, out, corpus=", ".join(sorted(set(cv.corpus))), with_grid=grid)
    return out / "report.md"
