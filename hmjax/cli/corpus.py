"""``hmjax corpus info ROOT``: load a corpus and print what was kept and excluded."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from hmjax.data.corpus.load import LAYOUTS, load_corpus

__all__ = ["add_arguments", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``hmjax corpus info``."""
    parser.add_argument("root", type=Path, help="corpus directory")
    parser.add_argument(
        "--layout",
        choices=("auto", *LAYOUTS),
        default="auto",
        help="corpus layout (auto: detected from ROOT, see hmjax.data.corpus.detect_layout)",
    )
    parser.add_argument(
        "--sessions",
        nargs="+",
        default=None,
        help="sessions to read (IEMOCAP: 1 2 ...; BEAT, BEAT2, GENEA: speakers)",
    )
    parser.add_argument("--exclude", type=Path, default=None, help="file of utterance ids to drop")
    parser.add_argument("--max-gap-s", type=float, default=0.25, help="longest motion gap filled")
    parser.add_argument(
        "--max-length-mismatch-s", type=float, default=0.1, help="audio/motion length tolerance"
    )
    parser.add_argument("--num-workers", type=int, default=None, help="processes (default: all)")
    parser.add_argument("--manifest", type=Path, default=None, help="write the parquet manifest")
    parser.add_argument("--max-lines", type=int, default=None, help="exclusion lines to print")


def run(args: argparse.Namespace) -> int:
    """Load, print the summary; exit 0 when at least one utterance is kept.

    Exit status 2, with one line on stderr, for a missing directory or exclusion list, a bad
    option value, or a manifest that cannot be written; bad files in the corpus are never
    fatal (they are listed as excluded).
    """
    root: Path = args.root
    if not root.is_dir():
        print(f"hmjax corpus info: {root}: no such directory", file=sys.stderr)
        return 2
    try:
        corpus = load_corpus(
            root,
            args.layout,
            sessions=args.sessions,
            exclude=args.exclude,
            max_gap_s=args.max_gap_s,
            max_length_mismatch_s=args.max_length_mismatch_s,
            num_workers=args.num_workers,
            keep_head=False,
        )
    except (FileNotFoundError, ValueError) as err:
        print(f"hmjax corpus info: {err}", file=sys.stderr)
        return 2
    print(f"{root} ({corpus.layout} layout)")
    print(corpus.summary(max_lines=args.max_lines))
    if args.manifest is not None:
        try:
            corpus.to_parquet(args.manifest)
        except OSError as err:
            print(f"hmjax corpus info: cannot write the manifest: {err}", file=sys.stderr)
            return 2
        print(f"manifest: {args.manifest}")
    return 0 if len(corpus) else 1
