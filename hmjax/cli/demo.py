"""``hmjax demo``: Table 1 and Figure 2 of the paper on the built-in SIMULATED corpus."""

from __future__ import annotations

import argparse

__all__ = ["add_arguments", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``hmjax demo``."""
    parser.add_argument("--out", default="outputs/demo", help="results folder (outputs/demo)")
    parser.add_argument("--data-dir", default="outputs/data", help="corpora folder (outputs/data)")
    parser.add_argument("--minutes", type=float, default=30.0, help="simulated audio minutes (30)")
    parser.add_argument("--seed", type=int, default=0, help="random seed (0)")
    parser.add_argument(
        "--seeds", type=int, nargs="+", default=None, help="protocol seeds (default 0 1 2 3 4)"
    )
    parser.add_argument("--no-grid", action="store_true", help="skip the states x iterations grid")
    parser.add_argument("--quiet", action="store_true", help="no progress bars")


def run(args: argparse.Namespace) -> int:
    """Run the demo job (:func:`hmjax.protocol.run_demo`); its exit status."""
    from hmjax.protocol import run_demo  # starts JAX: after --host-devices, not for --help
    from hmjax.protocol.jobs import DEMO_SEEDS

    status = run_demo(
        args.out,
        minutes=args.minutes,
        seed=args.seed,
        data_dir=args.data_dir,
        grid=not args.no_grid,
        progress=not args.quiet,
        seeds=args.seeds or DEMO_SEEDS,
    )
    return int(status or 0)
