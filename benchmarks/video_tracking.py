"""Head tracking from video: speed on one core, the whole command, agreement with a reference.

    .venv/bin/python benchmarks/video_tracking.py                 # speed on one clip
    .venv/bin/python benchmarks/video_tracking.py --reference     # + the table over real-pool
    .venv/bin/python benchmarks/video_tracking.py --command       # + the whole command, 2 cores

Speed: one core (``os.sched_setaffinity`` where available, thread pools limited to 1
before cv2/mediapipe load), decoding included. Command: ``hmjax corpus from-video`` on all
of real-pool with 2 workers (decoding, tracking, speech recognition, alignment, writing);
its real-time factor is wall time / seconds of video. Reference:
``../shared/data/real-pool`` (each ``NAME.mp4`` with ``NAME.headpose.csv`` from an
independent MediaPipe FaceLandmarker tracker); per clip and axis the Pearson r and the RMS
difference after removing each track's mean, on frames where both found a face.
"""

from __future__ import annotations

import os

for _var in (
    "OMP_NUM_THREADS",
    "OPENBLAS_NUM_THREADS",
    "MKL_NUM_THREADS",
    "TF_NUM_INTRAOP_THREADS",
):
    os.environ.setdefault(_var, "1")
os.environ.setdefault("TF_NUM_INTEROP_THREADS", "1")

import argparse  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

POOL = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "real-pool"
AXES = ("pitch", "yaw", "roll")


def compare(track, reference_csv: Path) -> dict:
    """Per-axis r and mean-removed RMS (degrees) of ``track`` against a reference CSV."""
    ref = pd.read_csv(reference_csv)
    n = min(len(ref), len(track.time_s))
    ok = track.face_found[:n] & (ref["face_found"].to_numpy()[:n] > 0)
    out = {
        "frames": n,
        "face_frac": float(track.face_found[:n].mean()),
        "cuts": int(track.cut.sum()),
    }
    for k, axis in enumerate(AXES):
        a = track.angles[:n, k][ok]
        b = ref[f"{axis}_deg"].to_numpy()[:n][ok]
        a, b = a - a.mean(), b - b.mean()
        out[f"r_{axis}"] = float(np.corrcoef(a, b)[0, 1]) if len(a) > 2 else float("nan")
        out[f"rms_{axis}"] = float(np.sqrt(np.mean((a - b) ** 2)))
        out[f"sd_{axis}"] = float(np.std(b))
        out[f"mean_diff_{axis}"] = float(
            np.mean(ref[f"{axis}_deg"].to_numpy()[:n][ok] - track.angles[:n, k][ok])
        )
    return out


def time_command() -> None:
    """Wall time of ``hmjax corpus from-video`` over real-pool on 2 workers, in a fresh
    output folder, against the seconds of video."""
    import subprocess
    import tempfile

    from hmjax.data.features.video import probe_video

    seconds = sum(probe_video(v).duration_s for v in POOL.glob("*.mp4"))
    code = "import sys; from hmjax.cli import main; sys.exit(main())"
    with tempfile.TemporaryDirectory() as out:
        start = time.perf_counter()
        command = ["corpus", "from-video", str(POOL), "--out", out, "--num-workers", "2"]
        subprocess.run([sys.executable, "-c", code, *command, "--quiet"], check=True)
        elapsed = time.perf_counter() - start
    print(
        f"hmjax corpus from-video, 2 workers: {seconds:.1f} s of video in {elapsed:.1f} s = "
        f"real-time factor {elapsed / seconds:.2f}"
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--reference", action="store_true", help="table over all of real-pool")
    parser.add_argument("--clip", default="EDTalk-uncrop_Obama", help="clip timed on one core")
    parser.add_argument("--command", action="store_true", help="time hmjax corpus from-video")
    args = parser.parse_args(argv)
    if not POOL.is_dir():
        print(f"no reference videos at {POOL}")
        return 1
    if args.command:  # before this process is pinned to one core (children inherit it)
        time_command()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    import cv2

    cv2.setNumThreads(1)
    from hmjax.data.features.facetrack import track_head

    video = POOL / f"{args.clip}.mp4"
    start = time.perf_counter()
    track = track_head(video)
    elapsed = time.perf_counter() - start
    print(
        f"tracking on one core: {len(track.time_s)} frames of {args.clip} "
        f"({track.width}x{track.height}) in {elapsed:.2f} s = "
        f"{len(track.time_s) / elapsed:.1f} frames/s (decoding included)"
    )
    if not args.reference:
        return 0
    rows = []
    for video in sorted(POOL.glob("*.mp4")):
        stats = compare(track_head(video), video.with_suffix("").with_suffix(".headpose.csv"))
        rows.append({"clip": video.stem, **stats})
    table = pd.DataFrame(rows)
    cols = [f"{m}_{a}" for m in ("r", "rms", "sd") for a in AXES]
    print()
    print("r: Pearson; rms: RMS difference (deg) after removing each track's mean;")
    print("sd: the reference's standard deviation (deg); cuts: shot cuts found (none exist)")
    print()
    print("| clip | frames | face | cuts | " + " | ".join(cols) + " |")
    print("|---" * (4 + len(cols)) + "|")
    for _, row in table.iterrows():
        cells = " | ".join(f"{row[c]:.3f}" if c.startswith("r_") else f"{row[c]:.2f}" for c in cols)
        print(
            f"| {row['clip']} | {row['frames']} | {row['face_frac']:.3f} | {row['cuts']} "
            f"| {cells} |"
        )
    med = " | ".join(
        f"{table[c].median():.3f}" if c.startswith("r_") else f"{table[c].median():.2f}"
        for c in cols
    )
    print(
        f"| **median** | {int(table['frames'].sum())} | {table['face_frac'].median():.3f} "
        f"| {int(table['cuts'].sum())} | {med} |"
    )
    print()
    for axis in AXES:
        print(
            f"mean(reference - track) {axis}: median over clips "
            f"{table[f'mean_diff_{axis}'].median():+.2f} deg"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
