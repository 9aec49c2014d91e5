"""``hmjax study build|serve|analyze``: the perceptual study's videos and page, the rating
server, and the analysis of the ratings (:mod:`hmjax.study`).

Each subcommand is a pair ``add_arguments(parser)`` / ``run(args)`` (:data:`build`,
:data:`serve`, :data:`analyze`), wired by :mod:`hmjax.cli`.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import NamedTuple

from hmjax.study.build import CONDITIONS, build_study
from hmjax.study.layout import StudyError
from hmjax.study.serve import TIMEOUT, make_server
from hmjax.study.store import MAX_RATERS

__all__ = ["Command", "analyze", "build", "serve"]


class Command(NamedTuple):
    """One subcommand: its options and what it runs (exit status)."""

    add_arguments: Callable[[argparse.ArgumentParser], None]
    run: Callable[[argparse.Namespace], int]


# ---- hmjax study build -----------------------------------------------------------------


def _add_build_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``hmjax study build``."""
    parser.add_argument(
        "--conditions", default="C1,C2,C3-1",
        help=f"comma-separated, from {','.join(CONDITIONS)} (C1,C2,C3-1)",
    )  # fmt: skip
    parser.add_argument("--segments", type=int, default=20, help="segments (20, as the paper)")
    parser.add_argument("--out", type=Path, required=True, help="study folder to write")
    parser.add_argument(
        "--corpus", type=Path, default=None,
        help="folder corpus with a parallel corpus (default: the SIMULATED demo corpus in "
        "outputs/data/demo-corpus, generated when missing)",
    )  # fmt: skip
    parser.add_argument("--parallel-root", type=Path, default=None, help="its parallel corpus")
    parser.add_argument(
        "--minutes", type=float, default=30.0, help="demo corpus minutes, if generated (30)"
    )
    parser.add_argument("--num-states", type=int, default=18, help="K of C1/C3 (18)")
    parser.add_argument("--c2-num-states", type=int, default=16, help="K of C2 (16)")
    parser.add_argument("--num-iters", type=int, default=4, help="EM iterations (4)")
    parser.add_argument("--smooth-hz", type=float, default=None, help="low-pass of the motion")
    parser.add_argument("--test-fraction", type=float, default=0.2, help="held-out share (0.2)")
    parser.add_argument("--seed", type=int, default=0, help="random seed (0)")
    parser.add_argument("--size", type=int, default=480, help="video size in pixels (480)")
    parser.add_argument("--overwrite", action="store_true", help="replace a study in --out")
    parser.add_argument("--quiet", action="store_true", help="no progress output")


def _build_settings(args: argparse.Namespace):
    """The protocol settings of the options (the paper's for the rest)."""
    from hmjax.protocol.config import ConditionsConfig, ModelConfig, Settings, TrainConfig

    return Settings(
        conditions=ConditionsConfig(
            num_states=args.num_states,
            num_iters=args.num_iters,
            c2_num_states=args.c2_num_states,
            c2_num_iters=args.num_iters,
        ),
        model=ModelConfig(smooth_hz=args.smooth_hz),
        train=TrainConfig(seed=args.seed),
        progress=not args.quiet,
    )


def _run_build(args: argparse.Namespace) -> int:
    """Build the study; 2 on bad settings or data."""
    try:
        settings = _build_settings(args)
        tick = time.perf_counter()
        study = build_study(
            args.out,
            args.conditions.split(","),
            args.segments,
            corpus_root=args.corpus,
            parallel_root=args.parallel_root,
            settings=settings,
            test_fraction=args.test_fraction,
            seed=args.seed,
            size=args.size,
            demo_minutes=args.minutes,
            overwrite=args.overwrite,
            progress=not args.quiet,
        )
    except (StudyError, FileNotFoundError, ValueError) as err:
        print(f"hmjax study build: error: {err}", file=sys.stderr)
        return 2
    print(
        f"study: {len(study.segments)} segments x {len(study.conditions)} conditions in "
        f"{study.root} ({time.perf_counter() - tick:.0f} s; corpus {study.corpus}); serve it "
        f"with `hmjax study serve {study.root}`"
    )
    return 0


# ---- hmjax study serve -----------------------------------------------------------------


def _add_serve_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``hmjax study serve``."""
    parser.add_argument("study", type=Path, help="study folder written by `hmjax study build`")
    parser.add_argument("--port", type=int, default=8000, help="port on 127.0.0.1 (8000)")
    parser.add_argument(
        "--ratings", type=Path, default=None, help="JSONL file of ratings (STUDY/ratings.jsonl)"
    )
    parser.add_argument("--per-rater", type=int, default=10, help="segments per rater (10)")
    parser.add_argument(
        "--max-raters", type=int, default=MAX_RATERS,
        help=f"raters taken at most, earlier runs' included ({MAX_RATERS})",
    )  # fmt: skip
    parser.add_argument(
        "--timeout", type=float, default=TIMEOUT,
        help=f"seconds before a stalled client is cut off ({TIMEOUT:g})",
    )  # fmt: skip
    parser.add_argument("--seed", type=int, default=None, help="seed of assignment and order")
    parser.add_argument("--quiet", action="store_true", help="no request log")


def _run_serve(args: argparse.Namespace) -> int:
    """Serve until interrupted."""
    try:
        server = make_server(
            args.study, args.ratings, args.per_rater, port=args.port, seed=args.seed,
            quiet=args.quiet, max_raters=args.max_raters, timeout=args.timeout,
        )  # fmt: skip
    except (StudyError, OSError) as err:
        print(f"hmjax study serve: error: {err}", file=sys.stderr)
        return 2
    store = server.store
    print(
        f"serving {len(store.study.segments)} segments x {len(store.study.conditions)} "
        f"conditions at {server.url} ({store.per_rater} per rater, at most {store.max_raters} "
        f"raters); ratings -> {store.ratings}"
    )
    try:
        server.serve_forever()
    except KeyboardInterrupt:
        pass
    finally:
        server.server_close()
    return 0


# ---- hmjax study analyze ---------------------------------------------------------------


def _add_analyze_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``hmjax study analyze``."""
    parser.add_argument("ratings", type=Path, help="ratings JSONL written by `hmjax study serve`")
    parser.add_argument("--out", type=Path, required=True, help="folder for the report")
    parser.add_argument(
        "--correction",
        choices=("holm", "bonferroni"),
        default="holm",
        help="adjustment of Dunn's pairwise p-values (holm)",
    )


def _run_analyze(args: argparse.Namespace) -> int:
    """Analyse and print the markdown summary; 2 on unusable input."""
    # pandas and scipy: only for this subcommand, not for build or serve.
    from hmjax.study.analyze import StudyDataError, read_ratings, write_report
    from hmjax.study.analyze import analyze as analyze_ratings

    try:
        analysis = analyze_ratings(read_ratings(args.ratings), args.correction)
    except StudyDataError as err:
        print(f"hmjax study analyze: error: {err}", file=sys.stderr)
        return 2
    paths = write_report(analysis, args.out, source=str(args.ratings))
    print(paths["markdown"].read_text())
    print("wrote " + ", ".join(str(p) for p in paths.values()))
    return 0


build = Command(_add_build_arguments, _run_build)
serve = Command(_add_serve_arguments, _run_serve)
analyze = Command(_add_analyze_arguments, _run_analyze)
