"""Quality control of a tracked head: which video frames a corpus may use, and why not.

A video's track (per-frame presentation times, angles, face found, shot cuts) becomes a
list of usable **stretches** ``[start_s, end_s)`` of the video and one report line per
problem:

1. frames without a face are missing;
2. an implausible jump (angular speed to the last accepted frame above
   ``max_speed_deg_s``, any axis) marks the frame missing, so a one-frame outlier of the
   tracker becomes a short gap; a lasting step becomes a long gap and splits;
3. the speaker not facing the camera (``|yaw| > max_abs_yaw_deg``) for longer than
   ``max_away_s`` is excluded (shorter turns are kept: people do look aside);
4. a run of missing frames longer than ``max_gap_s`` (seconds of missing frames, as the
   head-pose CSV reader measures it) ends a stretch; shorter runs stay inside it as
   ``face_found = 0`` rows that the reader fills;
5. a shot cut ends a stretch (the next shot starts a new one).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

__all__ = ["DEFAULT_LIMITS", "QualityLimits", "Stretch", "TrackQuality", "assess_track"]


class QualityLimits(NamedTuple):
    """Thresholds of :func:`assess_track` (seconds, degrees, degrees per second)."""

    max_gap_s: float = 0.25
    max_speed_deg_s: float = 600.0
    max_abs_yaw_deg: float = 45.0
    max_away_s: float = 1.0


DEFAULT_LIMITS = QualityLimits()


class Stretch(NamedTuple):
    """Usable video time ``[start_s, end_s)`` (seconds of the video)."""

    start_s: float
    end_s: float


class TrackQuality(NamedTuple):
    """What :func:`assess_track` found.

    Attributes:
        usable: (N,) frames the corpus may use (face found, no jump, not facing away).
        stretches: usable stretches in time order (short gaps inside).
        problems: one report line per problem found (gap, cut, jumps, facing away).
        face_fraction: fraction of frames with a face.
        jump_frames: frames dropped as implausible jumps.
    """

    usable: np.ndarray
    stretches: tuple[Stretch, ...]
    problems: tuple[str, ...]
    face_fraction: float
    jump_frames: int


def _wrap(delta: np.ndarray) -> np.ndarray:
    return (delta + 180.0) % 360.0 - 180.0


def assess_track(
    time_s: np.ndarray,
    angles: np.ndarray,
    face_found: np.ndarray,
    cut: np.ndarray | None = None,
    limits: QualityLimits = DEFAULT_LIMITS,
) -> TrackQuality:
    """Usable stretches of a head track (see the module docstring).

    Args:
        time_s: (N,) strictly increasing presentation times of the frames (seconds).
        angles: (N, 3) pitch, yaw, roll degrees (NaN where no face).
        face_found: (N,) bool.
        cut: (N,) bool, True at the first frame of a new shot (None: no cuts).
        limits: the thresholds.
    """
    t = np.asarray(time_s, float)
    a = np.asarray(angles, float).reshape(len(t), 3)
    n = len(t)
    found = np.asarray(face_found, bool) & np.all(np.isfinite(a), axis=1)
    cuts = np.zeros(n, bool) if cut is None else np.asarray(cut, bool)
    if n == 0:
        return TrackQuality(found, (), ("no video frame",), 0.0, 0)
    period = float(np.median(np.diff(t))) if n > 1 else 1.0 / 25.0
    face_fraction = float(found.mean())
    problems: list[str] = []
    if not found.any():
        return TrackQuality(found, (), ("no face found in any frame",), 0.0, 0)
    # 2. implausible jumps, against the last accepted frame of the same shot.
    usable = found.copy()
    ref = None
    jumps = 0
    for i in np.flatnonzero(found):
        if ref is not None and not cuts[ref + 1 : i + 1].any():
            dt = t[i] - t[ref]
            if dt <= limits.max_gap_s + period:
                speed = float(np.max(np.abs(_wrap(a[i] - a[ref])))) / dt
                if speed > limits.max_speed_deg_s:
                    usable[i] = False
                    jumps += 1
                    continue
        ref = i
    if jumps:
        problems.append(
            f"{jumps} frame(s) with an implausible jump (over {limits.max_speed_deg_s:g} deg/s) "
            "treated as missing"
        )
    # 3. facing away for long.
    away = usable & (np.abs(a[:, 1]) > limits.max_abs_yaw_deg)
    for first, last in _runs(away):
        span = t[last] - t[first] + period
        if span > limits.max_away_s:
            usable[first : last + 1] = False
            problems.append(
                f"not facing the camera (|yaw| > {limits.max_abs_yaw_deg:g} deg) "
                f"{t[first]:.2f}-{t[last] + period:.2f} s: excluded"
            )
    # 4-5. stretches: break at long gaps and at cuts.
    stretches: list[Stretch] = []
    good = np.flatnonzero(usable)
    if good.size == 0:
        problems.append("no usable frame left")
        return TrackQuality(usable, (), tuple(problems), face_fraction, jumps)
    start = good[0]
    prev = good[0]
    for i in good[1:]:
        missing = t[i] - t[prev] - period
        is_cut = cuts[prev + 1 : i + 1].any()
        if missing > limits.max_gap_s + 1e-9 or is_cut:
            stretches.append(Stretch(float(t[start]), float(t[prev] + period)))
            if missing > limits.max_gap_s + 1e-9:
                problems.append(
                    f"no usable face for {missing:.2f} s at {t[prev] + period:.2f}-{t[i]:.2f} s "
                    f"(longer than max_gap_s {limits.max_gap_s:g} s): split"
                )
            for at in prev + 1 + np.flatnonzero(cuts[prev + 1 : i + 1]):
                problems.append(f"shot cut at {t[at]:.2f} s: split")
            start = i
        prev = i
    stretches.append(Stretch(float(t[start]), float(t[prev] + period)))
    if t[good[0]] - t[0] > limits.max_gap_s:
        problems.insert(0, f"no usable face {t[0]:.2f}-{t[good[0]]:.2f} s: left out")
    if t[-1] - t[good[-1]] > limits.max_gap_s:
        last = t[good[-1]] + period
        problems.append(f"no usable face {last:.2f}-{t[-1] + period:.2f} s: left out")
    return TrackQuality(usable, tuple(stretches), tuple(problems), face_fraction, jumps)


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """``(first, last)`` indices of the runs of True."""
    idx = np.flatnonzero(mask)
    if idx.size == 0:
        return []
    breaks = np.flatnonzero(np.diff(idx) > 1)
    starts = np.concatenate([[idx[0]], idx[breaks + 1]])
    ends = np.concatenate([idx[breaks], [idx[-1]]])
    return list(zip(starts.tolist(), ends.tolist(), strict=True))
