"""One EM iteration of jDBN-3 at IEMOCAP scale: hmjax beside hmmlearn and dynamax.

Data: ~4,000 utterances with lognormal lengths (median 3.5 s, clipped to 1-15 s) at 120 fps,
about 1.95 M frames of 6-d speech + 3-d head drawn from a random 18-state model. All three
libraries get the same initial parameters (from hmjax's LBG) and the same frames, and each
runs in its own process (so peak memory is its own). hmmlearn fits the 9-d joint Gaussian
with a block-diagonal full covariance (``implementation="scaling"``); dynamax's GaussianHMM
has no masks, so it gets the same frames cut into equal sequences of the median length.

    python benchmarks/em_speed.py            # full scale
    python benchmarks/em_speed.py --quick    # 1/10 scale
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time

import numpy as np

FPS = 120
K, DS, DH = 18, 6, 3


def make_data(num_utts: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    lengths = np.clip(rng.lognormal(np.log(3.5 * FPS), 0.55, num_utts), FPS, 15 * FPS)
    lengths = lengths.astype(np.int64)
    means = rng.normal(0, 2, (K, DS + DH))
    factors = rng.normal(0, 0.4, (K, DS + DH, DS + DH))
    total = int(lengths.sum())
    # Sticky state chains: segments with geometric durations (mean 24 frames).
    durations = rng.geometric(1 / 24, total)
    states = np.repeat(rng.integers(0, K, len(durations)), durations)[:total]
    noise = rng.normal(size=(total, DS + DH))
    frames = means[states] + np.einsum("tij,tj->ti", factors[states], noise)
    frames[:, :DS] = frames[:, :DS] @ np.triu(np.ones((DS, DS))) * 0.3  # correlated speech
    return frames.astype(np.float32), lengths


def peak_mb() -> float:
    """Peak resident memory of this process (VmHWM; ru_maxrss would survive exec)."""
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def run_hmjax(data, params_file, iters):
    import jax

    import hmjax

    params, _ = hmjax.load(params_file)
    mesh = hmjax._util.devices.lanes_mesh()  # every host device (None: one)
    frames, lengths = data["frames"], data["lengths"]
    bounds = np.cumsum(lengths)[:-1]
    speech = np.split(frames[:, :DS], bounds)
    head = np.split(frames[:, DS:], bounds)
    t0 = time.perf_counter()
    batch, layout = hmjax.pack(speech, head, mesh=mesh)
    jax.block_until_ready(batch)
    pack_s = time.perf_counter() - t0
    reg, min_count = np.float32(1e-3), np.float32(1e-3)
    features = hmjax.jdbn.emissions.featurize(batch)
    times, logliks = [], []
    p = params
    for _ in range(iters + 1):  # the first call compiles
        t0 = time.perf_counter()
        p, info = hmjax.em_step(p, batch, features, reg, min_count, mesh=mesh)
        jax.block_until_ready(p)
        times.append(time.perf_counter() - t0)
        logliks.append(float(info.marginal_loglik))
    compile_s = times[0] - float(np.median(times[1:]))
    times = times[1:]
    finite = bool(np.all(np.isfinite(logliks)) and all(np.isfinite(np.asarray(x)).all() for x in p))
    return {
        "seconds_per_iter": float(np.median(times)),
        "compile_s": compile_s,
        "pack_s": pack_s,
        "padding": float(hmjax.jdbn.batching.padding_fraction(layout)),
        "lanes": f"{layout.num_lanes} x {layout.lane_length}",
        "finite": finite,
        "loglik_per_frame": logliks[0] / frames.shape[0],
        "devices": jax.local_device_count(),
    }


def run_hmmlearn(data, params_file, iters):
    from hmmlearn.hmm import GaussianHMM

    p = np.load(params_file)
    covs = np.zeros((K, DS + DH, DS + DH))
    covs[:, :DS, :DS] = p["speech_covs"]
    covs[:, DS:, DS:] = p["head_covs"]
    model = GaussianHMM(
        K,
        covariance_type="full",
        n_iter=1,
        init_params="",
        params="stmc",
        implementation="scaling",
        min_covar=1e-6,
        tol=-np.inf,
    )
    model.startprob_ = p["initial_probs"].astype(np.float64)
    model.transmat_ = p["transition_matrix"].astype(np.float64)
    model.means_ = np.concatenate([p["speech_means"], p["head_means"]], 1).astype(np.float64)
    model.covars_ = covs
    times = []
    for _ in range(iters):
        t0 = time.perf_counter()
        model.fit(data["frames"].astype(np.float64), data["lengths"])
        times.append(time.perf_counter() - t0)
    return {"seconds_per_iter": float(np.median(times)), "compile_s": 0.0}


def run_dynamax(data, params_file, iters):
    import jax
    import jax.numpy as jnp
    from dynamax.hidden_markov_model import GaussianHMM

    p = np.load(params_file)
    covs = np.zeros((K, DS + DH, DS + DH), np.float32)
    covs[:, :DS, :DS] = p["speech_covs"]
    covs[:, DS:, DS:] = p["head_covs"]
    hmm = GaussianHMM(K, DS + DH)
    params, props = hmm.initialize(
        jax.random.key(0),
        initial_probs=jnp.asarray(p["initial_probs"]),
        transition_matrix=jnp.asarray(p["transition_matrix"]),
        emission_means=jnp.concatenate([p["speech_means"], p["head_means"]], 1),
        emission_covariances=jnp.asarray(covs),
    )
    seq = int(np.median(data["lengths"]))
    frames = data["frames"][: (len(data["frames"]) // seq) * seq]
    emissions = jnp.asarray(frames.reshape(-1, seq, DS + DH))

    # fit_em may recompile per call: time calls of 1 and 1 + iters iterations after a warm-up
    # call, and take the difference, which removes any per-call cost.
    def timed(num_iters):
        t0 = time.perf_counter()
        out, _ = hmm.fit_em(params, props, emissions, num_iters=num_iters, verbose=False)
        jax.block_until_ready(out)
        return time.perf_counter() - t0

    first = timed(1)
    one = timed(1)
    per_iter = (timed(1 + iters) - one) / iters
    return {"seconds_per_iter": per_iter, "compile_s": max(first - per_iter, 0.0)}


WORKERS = {"hmjax": run_hmjax, "hmmlearn": run_hmmlearn, "dynamax": run_dynamax}


def worker(name, data_file, params_file, iters, out_file):
    data = dict(np.load(data_file))
    result = WORKERS[name](data, params_file, iters)
    result["peak_mb"] = peak_mb()
    with open(out_file, "w") as f:
        json.dump(result, f)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="1/10 scale")
    ap.add_argument("--iters", type=int, default=3, help="timed iterations per library")
    ap.add_argument("--skip", default="", help="comma-separated peers to skip")
    ap.add_argument("--worker", nargs=4, help=argparse.SUPPRESS)
    ap.add_argument("--host-devices", type=int, default=None, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.worker:
        if args.host_devices:
            os.environ["XLA_FLAGS"] = f"--xla_force_host_platform_device_count={args.host_devices}"
        worker(args.worker[0], args.worker[1], args.worker[2], args.iters, args.worker[3])
        return

    import jax

    import hmjax

    num_utts = 400 if args.quick else 4000
    frames, lengths = make_data(num_utts)
    print(
        f"data: {len(lengths)} utterances, {frames.shape[0]:,} frames "
        f"({frames.shape[0] / FPS / 60:.0f} min), K={K}, dims {DS}+{DH}, float32"
    )
    bounds = np.cumsum(lengths)[:-1]
    t0 = time.perf_counter()
    params = hmjax.init_lbg(
        jax.random.key(0), np.split(frames[:, :DS], bounds), np.split(frames[:, DS:], bounds), K
    )
    print(f"LBG initialisation: {time.perf_counter() - t0:.1f} s")
    cores = os.cpu_count() or 1
    runs = [("hmjax", None), ("hmjax", cores), ("hmmlearn", None), ("dynamax", None)]
    skip = set(filter(None, args.skip.split(",")))
    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        data_file, params_file = f"{tmp}/data.npz", f"{tmp}/params.npz"
        np.savez(data_file, frames=frames, lengths=lengths)
        hmjax.save(params_file, params)
        for name, devices in runs:
            if name in skip or (devices is not None and devices < 2):
                continue
            label = name if devices is None else f"{name} ({devices} host devices)"
            out_file = f"{tmp}/{name}-{devices}.json"
            cmd = [
                sys.executable,
                __file__,
                "--iters",
                str(args.iters),
                "--worker",
                name,
                data_file,
                params_file,
                out_file,
            ]
            if devices:
                cmd += ["--host-devices", str(devices)]
            print(f"running {label} ...", flush=True)
            subprocess.run(cmd, check=True)
            with open(out_file) as f:
                results[label] = json.load(f)

    base = min((r["seconds_per_iter"], k) for k, r in results.items() if k.startswith("hmjax"))
    best_s, best = base
    print(f"\n{'library':<28}{'s/iter':>10}{'compile s':>11}{'peak MB':>10}{'vs best hmjax':>15}")
    for label, r in results.items():
        ratio = r["seconds_per_iter"] / best_s
        print(
            f"{label:<28}{r['seconds_per_iter']:>10.3f}{r['compile_s']:>11.2f}"
            f"{r['peak_mb']:>10.0f}{ratio:>14.1f}x"
        )
    for label, r in results.items():
        if label.startswith("hmjax"):
            print(
                f"{label}: lanes {r['lanes']}, padding {r['padding']:.1%}, pack "
                f"{r['pack_s']:.2f} s, finite {r['finite']}, "
                f"loglik/frame {r['loglik_per_frame']:.3f}"
            )
    targets = {"hmmlearn": 60.0, "dynamax": 25.0}
    for peer, target in targets.items():
        if peer in results:
            ratio = results[peer]["seconds_per_iter"] / best_s
            verdict = "meets" if ratio >= target else "MISSES"
            print(
                f"speed-up of {best} over {peer}: {ratio:.1f}x ({verdict} the {target:.0f}x goal)"
            )
    compile_s = results[best]["compile_s"]
    print(
        f"compile time of {best}: {compile_s:.2f} s "
        f"({'meets' if compile_s < 5 else 'MISSES'} the 5 s goal)"
    )


if __name__ == "__main__":
    main()
