"""``hmjax corpus train ROOT --out DIR``: ``hmjax speak`` models trained on your corpus."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from hmjax.data.corpus.load import LAYOUTS
from hmjax.data.tts import TTSError
from hmjax.data.tts.voices import resolve_voice
from hmjax.live.agent.train import train_corpus_models

__all__ = ["add_arguments", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``hmjax corpus train``."""
    parser.description = (
        "Train the four models of hmjax speak (C1, C2, C3-1, C3-2) on a corpus and its "
        "parallel corpus for one voice (build it first: hmjax corpus parallel ROOT)."
    )
    parser.add_argument("root", type=Path, help="the natural corpus (any layout)")
    parser.add_argument("--out", type=Path, required=True, help="folder of the model files")
    parser.add_argument(
        "--voice", default="female", help="the TTS voice (female, male or BACKEND:VOICE)"
    )
    parser.add_argument(
        "--layout", choices=("auto", *LAYOUTS), default="auto", help="corpus layout"
    )
    parser.add_argument("--parallel-root", type=Path, default=None, help="default ROOT-parallel")
    parser.add_argument("--seed", type=int, default=0, help="seed of the initialisation")
    parser.add_argument("--num-workers", type=int, default=None, help="processes (default all)")
    parser.add_argument("--quiet", action="store_true", help="no progress bars")


def run(args: argparse.Namespace) -> int:
    """Train and print the model files; exit 2, with one line on stderr, for bad input."""
    try:
        voice = resolve_voice(args.voice)
        models = train_corpus_models(
            args.root,
            voice,
            args.out,
            layout=args.layout,
            parallel_root=args.parallel_root,
            seed=args.seed,
            num_workers=args.num_workers,
            progress=not args.quiet,
        )
    except (FileNotFoundError, ValueError, TTSError) as err:
        print(f"hmjax corpus train: {err}", file=sys.stderr)
        return 2
    for condition, path in models.items():
        print(f"{condition}: {path}")
    print(
        f'use: hmjax speak "Hello there." --voice {voice.label} --model {models["C3-1"]} --out DIR'
    )
    return 0
