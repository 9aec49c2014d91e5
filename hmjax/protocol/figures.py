"""Figures from result rows: Figure 2 (KLD, turn and global CCA over states x iterations,
one heat map per metric and condition family, the paper's choice framed and the best cell
starred), example trajectories, the metrics over seeds x folds, speed and acceleration
histograms.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from hmjax.protocol.config import BASELINES, CONDITIONS
from hmjax.protocol.stats import ROWS, _units

__all__ = ["figure2", "histogram_figure", "metric_figure", "trajectory_figure"]


_PANELS = (
    ("kld", "KLD  KL(p_orig ‖ q_synth)", "viridis_r"),
    ("cca_sh_turn", "turn-level CCA_s&h", "viridis"),
    ("cca_sh_global", "global CCA_s&h", "viridis"),
)


def _stroke():
    from matplotlib import patheffects

    return patheffects.withStroke(linewidth=1.5, foreground="black")


def figure2(
    rows: pd.DataFrame,
    path: str | Path,
    *,
    corpus: str = "",
    chosen: Mapping[str, tuple[int, int]] | None = None,
) -> Path:
    """Figure 2: metrics over states x iterations for the natural (M1) and C2 grids, and
    the adaptation iterations of C3-1/C3-2; the paper's (or selected) cell framed."""
    from matplotlib.figure import Figure  # no pyplot: no global backend switch
    from matplotlib.patches import Rectangle

    rows = rows[rows.level == "fold"] if "level" in rows else rows
    chosen = dict(chosen or {"M1": (18, 4), "C2": (16, 4)})
    families = [c for c in ("M1", "C2") if c in set(rows.condition)]
    adapt = [c for c in ("C3-1", "C3-2") if c in set(rows.condition)]
    nrows = len(families) + (1 if adapt else 0)
    fig = Figure(figsize=(15, 3.6 * nrows + 0.8))
    axes = fig.subplots(nrows, 3, squeeze=False)
    for r, condition in enumerate(families):
        sub = rows[rows.condition == condition]
        for col, (metric, title, cmap) in enumerate(_PANELS):
            ax = axes[r, col]
            grid = sub[sub.metric == metric].pivot_table(
                index="iteration", columns="num_states", values="value", aggfunc="mean"
            )
            if grid.empty:
                ax.axis("off")
                continue
            values = grid.to_numpy()
            norm = None
            if (
                metric == "kld"
                and np.nanmin(values) > 0
                and np.nanmax(values) > 10 * np.nanmin(values)
            ):
                from matplotlib.colors import LogNorm

                norm = LogNorm(np.nanmin(values), np.nanmax(values))
            im = ax.imshow(values, origin="lower", aspect="auto", cmap=cmap, norm=norm)
            if values.size <= 80:
                for (yi, xi), v in np.ndenumerate(values):
                    if np.isfinite(v):
                        ax.text(
                            xi,
                            yi,
                            f"{v:.3g}" if metric == "kld" else f"{v:.3f}",
                            ha="center",
                            va="center",
                            fontsize=8,
                            color="white",
                            path_effects=[_stroke()],
                        )
            ax.set_xticks(range(grid.shape[1]), [str(k) for k in grid.columns])
            ax.set_yticks(range(grid.shape[0]), [str(i) for i in grid.index])
            ax.set_xlabel("number of states K")
            ax.set_ylabel("EM iterations")
            ax.set_title(f"{condition}: {title}", fontsize=10)
            fig.colorbar(im, ax=ax, fraction=0.046)
            best = np.unravel_index(
                np.nanargmin(values) if metric == "kld" else np.nanargmax(values), values.shape
            )
            ax.plot(
                best[1] + 0.32,
                best[0] + 0.3,
                marker="*",
                color="white",
                markersize=12,
                markeredgecolor="black",
            )
            pick = chosen.get(condition)
            if pick and pick[0] in grid.columns and pick[1] in grid.index:
                x, y = list(grid.columns).index(pick[0]), list(grid.index).index(pick[1])
                ax.add_patch(
                    Rectangle((x - 0.5, y - 0.5), 1, 1, fill=False, lw=2.5, edgecolor="red")
                )
    if adapt:
        r = nrows - 1
        for col, (metric, title, _) in enumerate(_PANELS):
            ax = axes[r, col]
            for condition, style in zip(adapt, ("-o", "--s"), strict=False):
                sub = rows[(rows.condition == condition) & (rows.metric == metric)]
                k = chosen.get("M1", (None,))[0]
                if k in set(sub.num_states):
                    sub = sub[sub.num_states == k]
                curve = sub.groupby("iteration").value.mean()
                ax.plot(curve.index, curve.to_numpy(), style, label=condition)
                pick = chosen.get(condition)
                if pick and pick[1] in curve.index:
                    ax.plot(pick[1], curve[pick[1]], "o", ms=14, mfc="none", mec="red", mew=2)
            ax.set_xlabel("MAP adaptation iterations")
            ax.xaxis.get_major_locator().set_params(integer=True)
            ax.set_title(f"adaptation: {title}", fontsize=10)
            ax.grid(alpha=0.3)
            ax.legend()
    label = f" — {corpus}" if corpus else ""
    simulated = " (SIMULATED data)" if "simulated" in corpus.lower() else ""
    fig.suptitle(
        f"Figure 2{label}{simulated}: validation grid (yellow = better); red frame = setting "
        "used for Table 1, star = best cell of the panel",
        fontsize=11,
    )
    fig.tight_layout()
    return _save(fig, path)


def trajectory_figure(
    examples: Mapping[str, Sequence],
    path: str | Path,
    *,
    corpus: str = "",
    fps: float = 120.0,
    title: str = "Example head trajectories per condition",
    order: Sequence[str] | None = None,
) -> Path:
    """Original vs synthesized head angles of one example utterance per row (``examples``:
    ``{row name: [Trajectory, ...]}``, rows in ``order``, default conditions then
    baselines)."""
    from matplotlib.figure import Figure  # no pyplot: no global backend switch

    names = [c for c in (order or ROWS) if c in examples and examples[c]]
    names += [c for c in examples if c not in names and examples[c]]
    angles = ("pitch", "yaw", "roll")
    fig = Figure(figsize=(14, 2.1 * len(names) + 0.8))
    axes = fig.subplots(len(names), 3, squeeze=False, sharex="row")
    for r, c in enumerate(names):
        utt, voice, original, synth = examples[c][0]
        t = np.arange(len(original)) / fps
        for a in range(3):
            ax = axes[r, a]
            ax.plot(t, original[:, a], color="0.25", lw=1.4, label="original")
            if c != "original":
                ax.plot(t, synth[:, a], color="tab:red", lw=1.4, label="synthesized")
            ax.set_title(f"{c} · {utt}{' · ' + voice if voice else ''} · {angles[a]}", fontsize=9)
            ax.set_ylabel("degrees")
            ax.grid(alpha=0.3)
            if r == len(names) - 1:
                ax.set_xlabel("time (s)")
    axes[0, 0].legend(loc="upper right", fontsize=8)
    simulated = " (SIMULATED data)" if "simulated" in corpus.lower() else ""
    fig.suptitle(f"{title} — {corpus}{simulated}", fontsize=11)
    height = fig.get_figheight()
    fig.tight_layout(rect=(0, 0, 1, 1 - 0.45 / height))  # room for the title
    return _save(fig, path)


def _save(fig, path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    return path


#: The panels of :func:`metric_figure`: (metric, title).
METRIC_PANELS = (
    ("cca_sh_turn", "turn-level CCA_s&h (higher: more coupled to speech)"),
    ("cca_h_turn", "turn-level CCA_h (higher: closer to the original)"),
    ("kld", "Gaussian KLD (lower)"),
    ("amplitude_ratio", "amplitude ratio (1 = original)"),
    ("beat_consistency", "beat consistency (original = target)"),
    ("fd_pose", "Fréchet distance, pose (lower)"),
    ("fd_velocity", "Fréchet distance, velocity windows (lower)"),
    ("hellinger_velocity", "Hellinger, speed histogram (lower)"),
    ("jerk", "mean jerk, deg/s³ (original = target)"),
)


def metric_figure(rows: pd.DataFrame, path: str | Path, *, corpus: str = "") -> Path:
    """Per-condition distributions of the metrics over the (seed, fold) units: a box per
    condition and baseline with every unit as a dot, the recorded motion's mean as a
    dashed line."""
    from matplotlib.figure import Figure

    rows = rows[rows.level == "fold"]
    names = [c for c in ROWS if c in set(rows.condition)]
    panels = [(m, t) for m, t in METRIC_PANELS if m in set(rows.metric)]
    ncols = 3
    nrows = -(-len(panels) // ncols)
    fig = Figure(figsize=(5.2 * ncols, 3.4 * nrows + 0.8))
    axes = fig.subplots(nrows, ncols, squeeze=False)
    colours = {c: ("tab:blue" if c in CONDITIONS else "tab:gray") for c in names}
    jitter = np.random.default_rng(0)
    for ax, (metric, title) in zip(axes.flat, panels, strict=False):
        data = [
            rows[(rows.condition == c) & (rows.metric == metric)].value.dropna().to_numpy()
            for c in names
        ]
        keep = [i for i, d in enumerate(data) if len(d) and np.all(np.isfinite(d))]
        if not keep:
            ax.axis("off")
            continue
        box = ax.boxplot(
            [data[i] for i in keep],
            positions=keep,
            widths=0.6,
            patch_artist=True,
            showfliers=False,
        )
        for patch, i in zip(box["boxes"], keep, strict=True):
            patch.set(facecolor=colours[names[i]], alpha=0.35)
        for i in keep:
            x = i + jitter.uniform(-0.15, 0.15, len(data[i]))
            ax.plot(x, data[i], "o", ms=2.5, color=colours[names[i]], alpha=0.8)
        if "original" in names:
            ref = data[names.index("original")]
            if len(ref) and np.all(np.isfinite(ref)):
                ax.axhline(ref.mean(), ls="--", color="0.3", lw=1)
        shown = np.concatenate([data[i] for i in keep])
        positive = shown[shown > 0]
        if positive.size and positive.max() > 100 * np.median(positive):
            ax.set_yscale("log")  # e.g. the KLD of a still head (no variance) is ~1e19
        ax.set_xticks(range(len(names)), names, rotation=35, fontsize=8)
        ax.set_title(title, fontsize=9)
        ax.grid(alpha=0.3, axis="y")
    for ax in list(axes.flat)[len(panels) :]:
        ax.axis("off")
    simulated = " (SIMULATED data)" if "simulated" in corpus.lower() else ""
    units = rows.groupby(_units(rows)).ngroups
    fig.suptitle(
        f"Metrics per condition (blue) and baseline (gray) over {units} seed x fold units "
        f"— {corpus}{simulated}",
        fontsize=11,
    )
    fig.tight_layout()
    return _save(fig, path)


def histogram_figure(rows: pd.DataFrame, path: str | Path, *, corpus: str = "") -> Path:
    """Speed and acceleration-magnitude histograms of the recorded motion vs every
    condition's (Table 1's synthesis) and every synthesis variant's, averaged over units."""
    from matplotlib.figure import Figure

    hist = rows[rows.level == "histogram"]
    kinds = [k for k in ("velocity", "acceleration") if f"hist_{k}" in set(hist.metric)]
    fig = Figure(figsize=(7 * max(len(kinds), 1) + 2.5, 4.8))
    axes = fig.subplots(1, max(len(kinds), 1), squeeze=False)[0]
    units = {"velocity": "deg/s", "acceleration": "deg/s²"}
    for ax, kind in zip(axes, kinds, strict=False):
        sub = hist[hist.metric == f"hist_{kind}"]
        fold = rows[rows.level == "fold"]
        table = set(zip(fold.condition, fold.synthesis, strict=True))
        first = next((c for c in CONDITIONS if c in set(sub.condition)), None)
        curves = sub.groupby(["condition", "synthesis", "bin"]).value.mean()
        for (condition, label), curve in curves.groupby(level=[0, 1]):
            curve = curve.droplevel([0, 1])
            if condition == "original":
                style = dict(color="black", lw=2.6, label="original", zorder=5)
            elif condition == "still":
                continue  # every frame in the first bin
            elif condition in BASELINES:
                style = dict(lw=1.2, ls=":", label=condition)
            elif (condition, label) in table:
                style = dict(lw=1.4, label=f"{condition} ({label})")
            elif condition == first:  # the synthesis variants of the first compared condition
                style = dict(lw=1.1, ls="--", label=f"{condition} {label}")
            else:
                continue
            ax.step(curve.index, curve.to_numpy(), where="post", **style)
        ax.set_yscale("log")
        ax.set_xlabel(f"{'speed' if kind == 'velocity' else 'acceleration'} ({units[kind]})")
        ax.set_ylabel("share of frames")
        ax.set_title(f"{kind} magnitude histogram", fontsize=10)
        ax.grid(alpha=0.3)
    if kinds:
        axes[-1].legend(fontsize=7, loc="center left", bbox_to_anchor=(1.01, 0.5))
    simulated = " (SIMULATED data)" if "simulated" in corpus.lower() else ""
    fig.suptitle(f"Head motion histograms, original vs generated — {corpus}{simulated}")
    fig.tight_layout()
    return _save(fig, path)
