"""Wall time of the whole protocol at IEMOCAP scale (``make bench-protocol``).

Generated features of IEMOCAP's size (~4,000 utterances, lognormal lengths with a median of
3.5 s, ~270 minutes at 120 fps; 6-d speech, 3-d head, two synthetic voices) run through
both validation grids (natural and C2 training, K = 8..26 step 2 x 1..6 iterations, plus
1..6 MAP iterations for C3-1 / C3-2) and Table 1's 5-fold CV of the five conditions, with
the paper's settings. Prints the wall time of each stage. Features are generated in memory
(feature extraction is timed by ``make bench-features``); the JAX compilation cache is
cleared first unless ``--warm``.

    python benchmarks/protocol_speed.py [--utterances 4000] [--states 8 10 ...] [--warm]
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
import time
from pathlib import Path


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--utterances", type=int, default=4000)
    parser.add_argument("--states", type=int, nargs="*", default=list(range(8, 28, 2)))
    parser.add_argument("--warm", action="store_true", help="keep the compilation cache")
    parser.add_argument("--cache", default=".cache/hmjax/bench-protocol-jax")
    parser.add_argument("--out", default=None, help="output dir (default: a temp dir)")
    args = parser.parse_args(argv)

    from hmjax.protocol.config import DataConfig, EvalConfig, LauncherConfig, ModelConfig
    from hmjax.protocol.jobs import Job
    from hmjax.protocol.run import reproduce

    if not args.warm:
        shutil.rmtree(args.cache, ignore_errors=True)
    out = Path(args.out or tempfile.mkdtemp(prefix="hmjax-bench-protocol-"))
    job = Job(
        data=DataConfig(source="simulated_features", num_utterances=args.utterances, median_s=3.5),
        model=ModelConfig(grid_states=tuple(args.states)),
        # The paper's protocol: no baselines or synthesis variants (issue 16's evidence).
        eval=EvalConfig(baselines=(), synthesis_variants=()),
        launcher=LauncherConfig(progress=False, compilation_cache=args.cache),
        output_dir=str(out),
        grid=True,
    )
    start = time.perf_counter()
    status = reproduce(job)
    total = time.perf_counter() - start
    import jax

    print()
    print(
        f"protocol benchmark: {args.utterances} utterances, grid K={args.states} x 1-"
        f"{job.train.grid_iters} iterations (natural, C2, MAP), 5-fold CV x 5 conditions"
    )
    print(
        f"devices: {jax.local_device_count()} x {jax.devices()[0].platform}; compilation "
        f"cache {'warm' if args.warm else 'cold'}"
    )
    for name, seconds in job.stages.items():
        print(f"  {name:<22s} {seconds:8.1f} s")
    print(f"  {'wall (this process)':<22s} {total:8.1f} s   (goal: < 300 s on 2 cores)")
    print(f"results: {out}")
    return status


if __name__ == "__main__":
    raise SystemExit(main())
