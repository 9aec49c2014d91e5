"""``hmjax corpus info ROOT``: load a corpus and print what was kept and excluded."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

__all__ = ["add_arguments", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``hmjax corpus info``."""
    parser.add_argument("root", type=Path, help="corpus directory")
    parser.add_argument(
        "--layout",
        choices=("auto", "folder", "iemocap"),
        default="auto",
        help="corpus layout (auto: iemocap when ROOT holds SessionN directories)",
    )
    parser.add_argument("--sessions", nargs="+", default=None, help="IEMOCAP sessions (1 2 ...)")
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
    from hmjax.corpus.folder import load_folder
    from hmjax.corpus.iemocap import load_iemocap

    root: Path = args.root
    if not root.is_dir():
        print(f"hmjax corpus info: {root}: no such directory", file=sys.stderr)
        return 2
    layout = args.layout
    if layout == "auto":
        layout = "iemocap" if any(root.glob("Session[0-9]*")) else "folder"
    common = dict(
        max_gap_s=args.max_gap_s,
        max_length_mismatch_s=args.max_length_mismatch_s,
        num_workers=args.num_workers,
        keep_head=False,
    )
    try:
        if layout == "iemocap":
            corpus = load_iemocap(root, args.sessions, exclude=args.exclude, **common)
        else:
            corpus = load_folder(root, **common)
    except (FileNotFoundError, ValueError) as err:
        print(f"hmjax corpus info: {err}", file=sys.stderr)
        return 2
    print(f"{root} ({layout} layout)")
    print(corpus.summary(max_lines=args.max_lines))
    if args.manifest is not None:
        try:
            corpus.to_parquet(args.manifest)
        except OSError as err:
            print(f"hmjax corpus info: cannot write the manifest: {err}", file=sys.stderr)
            return 2
        print(f"manifest: {args.manifest}")
    return 0 if len(corpus) else 1
