"""``hmjax corpus demo --out DIR``: write the SIMULATED IEMOCAP-shaped demo corpus.

The corpus is :func:`hmjax.data.simulated.generate_demo_corpus`'s; this module parses the
options and prints the summary.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from hmjax.data.simulated import DEFAULT_PARALLEL_VOICES, DemoCorpusError, generate_demo_corpus

__all__ = ["add_arguments", "run"]


def _seed(text: str) -> int:
    try:
        value = int(text, 10)
    except ValueError:
        raise argparse.ArgumentTypeError(f"seed must be an integer, got {text!r}") from None
    return value


def _minutes(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"minutes must be a number, got {text!r}") from None
    if not math.isfinite(value) or value <= 0:
        raise argparse.ArgumentTypeError(f"minutes must be positive, got {text!r}")
    return value


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``hmjax corpus demo``."""
    parser.add_argument("--out", type=Path, required=True, help="corpus folder to write")
    parser.add_argument("--minutes", type=_minutes, default=30.0, help="audio minutes (30)")
    parser.add_argument("--seed", type=_seed, default=0, help="random seed, an integer (0)")
    parser.add_argument("--overwrite", action="store_true", help="replace a demo corpus in --out")
    parser.add_argument(
        "--parallel-voices",
        nargs="*",
        default=list(DEFAULT_PARALLEL_VOICES),
        help="espeak voices of the parallel corpus (none: skip it)",
    )
    parser.add_argument("--num-workers", type=int, default=None, help="processes (default all)")
    parser.add_argument("--quiet", action="store_true", help="no progress bars")


def run(args: argparse.Namespace) -> int:
    """Generate and print the summary; 0 when every utterance was made, 1 when some failed."""
    try:
        demo = generate_demo_corpus(
            args.out,
            args.minutes,
            args.seed,
            overwrite=args.overwrite,
            parallel_voices=args.parallel_voices,
            num_workers=args.num_workers,
            progress=not args.quiet,
        )
    except DemoCorpusError as err:
        print(f"hmjax corpus demo: error: {err}", file=sys.stderr)
        return 2
    print(demo.summary())
    failed = demo.failed or (
        demo.parallel is not None and any(v.failed for v in demo.parallel.voices)
    )
    return 1 if failed else 0
