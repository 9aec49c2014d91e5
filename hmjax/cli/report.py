"""``hmjax report OUT``: the one-page results report of a protocol run, from its parts."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

__all__ = ["add_arguments", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``hmjax report``."""
    parser.description = (
        "Rewrite OUT/report.md (Table 1 and 1b with the baselines, the computed conclusions, "
        "the synthesis methods, the figures) and OUT/table1.md from the parquet parts under "
        "OUT/results of a protocol run (make demo, experiments/reproduce.py)."
    )
    parser.add_argument("out", type=Path, help="the run's output folder (e.g. outputs/demo)")
    parser.add_argument(
        "--config-hash", default=None, help="report this configuration (default: the largest)"
    )
    parser.add_argument(
        "--variants",
        action="store_true",
        help="write OUT/variants.md: the paper's orderings under every configuration in OUT",
    )


def run(args: argparse.Namespace) -> int:
    """Write the report and print its path; exit 2, with one line on stderr, for bad input."""
    from hmjax.protocol.jobs import InputError
    from hmjax.protocol.reports import report

    try:
        path = report(args.out, args.config_hash, variants=args.variants)
    except InputError as error:
        print(f"hmjax report: {error}", file=sys.stderr)
        return 2
    print(path.read_text().split("\n## Figures")[0])
    print(f"report: {path}")
    return 0
