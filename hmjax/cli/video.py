"""``hmjax corpus from-video INPUT... --out DIR``: a folder corpus from talking-head videos."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

__all__ = ["add_arguments", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``hmjax corpus from-video``."""
    parser.add_argument(
        "inputs", nargs="+", type=Path, help="video files or folders (mp4 mkv mov webm avi)"
    )
    parser.add_argument("--out", type=Path, required=True, help="the corpus folder to write")
    parser.add_argument(
        "--transcripts", type=Path, default=None, help="folder of NAME.srt|.vtt|.txt"
    )
    parser.add_argument("--speaker", default=None, help="speaker of all videos (default: stem)")
    parser.add_argument(
        "--segment",
        choices=("pauses", "none"),
        default="pauses",
        help="pauses: 1-15 s utterances cut at pauses; none: one utterance per video",
    )
    parser.add_argument("--min-s", type=float, default=1.0, help="shortest utterance (pauses)")
    parser.add_argument("--max-s", type=float, default=15.0, help="longest utterance (pauses)")
    parser.add_argument(
        "--smooth-hz", type=float, default=None, help="low-pass the angles (raw track kept)"
    )
    parser.add_argument("--max-gap-s", type=float, default=0.25, help="longest faceless gap kept")
    parser.add_argument(
        "--max-abs-yaw-deg", type=float, default=45.0, help="facing away beyond this for 1 s"
    )
    parser.add_argument("--num-workers", type=int, default=None, help="processes (default all)")
    parser.add_argument("--force", action="store_true", help="rebuild unchanged videos")
    parser.add_argument("--quiet", action="store_true", help="no progress bars")


def run(args: argparse.Namespace) -> int:
    """Build, print one line per video; 0 when at least one utterance is in the corpus, 1
    otherwise, 2 (one line on stderr) for a missing input or a bad option value."""
    from hmjax.data.video import build_corpus

    if args.num_workers is not None and args.num_workers < 1:
        print("hmjax corpus from-video: --num-workers must be >= 1", file=sys.stderr)
        return 2
    try:
        report = build_corpus(
            args.inputs,
            args.out,
            transcripts=args.transcripts,
            speaker=args.speaker,
            segment=args.segment,
            min_s=args.min_s,
            max_s=args.max_s,
            smooth_hz=args.smooth_hz,
            max_gap_s=args.max_gap_s,
            max_abs_yaw_deg=args.max_abs_yaw_deg,
            num_workers=args.num_workers,
            progress=not args.quiet,
            force=args.force,
        )
    except (FileNotFoundError, ValueError) as err:
        print(f"hmjax corpus from-video: {err}", file=sys.stderr)
        return 2
    except ImportError as err:
        print(f"hmjax corpus from-video: {err}", file=sys.stderr)
        return 2
    print(report.summary())
    print(f"report: {report.report_path}")
    return 0 if report.utterances else 1
