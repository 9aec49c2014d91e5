"""``hmjax corpus parallel ROOT``: build the time-aligned TTS parallel corpus (Sec. 4.1)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from hmjax.data.corpus.load import LAYOUTS, load_corpus
from hmjax.data.parallel.builder import build_parallel_corpus
from hmjax.data.tts import BACKENDS, DEFAULT_VOICES

__all__ = ["add_arguments", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``hmjax corpus parallel``."""
    parser.add_argument(
        "root", type=Path, help="the natural corpus (any layout of hmjax corpus info)"
    )
    parser.add_argument(
        "--layout",
        choices=("auto", *LAYOUTS),
        default="auto",
        help="corpus layout (auto: detected from ROOT)",
    )
    parser.add_argument(
        "--sessions",
        nargs="+",
        default=None,
        help="sessions to build (IEMOCAP: 1 2 ...; BEAT, BEAT2, GENEA: speakers)",
    )
    parser.add_argument("--out", type=Path, default=None, help="output (default ROOT-parallel)")
    parser.add_argument(
        "--voices", nargs="+", default=list(DEFAULT_VOICES), help="TTS voices (male, female)"
    )
    parser.add_argument("--backend", choices=BACKENDS, default="espeak", help="TTS engine")
    parser.add_argument("--mary-url", default=None, help="MaryTTS server base URL")
    parser.add_argument("--num-workers", type=int, default=None, help="processes (default all)")
    parser.add_argument("--no-fill", action="store_true", help="keep digital silence")
    parser.add_argument("--no-features", action="store_true", help="skip feature extraction")
    parser.add_argument("--force", action="store_true", help="rebuild cached utterances")
    parser.add_argument("--quiet", action="store_true", help="no progress bars")


def run(args: argparse.Namespace) -> int:
    """Build, print the alignment report; 0 when every utterance was built, 1 otherwise."""
    root: Path = args.root
    if not root.is_dir():
        print(f"hmjax corpus parallel: {root}: no such directory", file=sys.stderr)
        return 2
    corpus = load_corpus(
        root,
        args.layout,
        sessions=args.sessions,
        num_workers=args.num_workers,
        progress=not args.quiet,
        keep_head=False,
    )
    options = {"base_url": args.mary_url} if args.mary_url else {}
    built = build_parallel_corpus(
        corpus,
        args.out,
        voices=args.voices,
        backend=args.backend,
        backend_options=options,
        fill=not args.no_fill,
        features=not args.no_features,
        num_workers=args.num_workers,
        force=args.force,
        progress=not args.quiet,
    )
    if corpus.excluded:
        print(f"natural corpus: {len(corpus.excluded)} utterances excluded by the reader:")
        print(corpus.summary(max_lines=20))
    print(built.report())
    return 0 if all(not v.failed for v in built.voices) and len(corpus) else 1
