r"""Trivial head-motion generators to compare a model with (host-side numpy, no JAX).

- :func:`still`: a constant neutral pose (the floor any model must beat on naturalness);
- :func:`wobbler`: the procedural "wobbler" of robot and avatar projects, one sinusoid per
  axis, gated by speech activity so the head moves while the speaker talks;
- :func:`shuffled`: real motion of another utterance (natural, but not driven by this
  speech; the mismatched-pair chance baseline as a generator);
- :func:`original`: the recorded motion itself (the ceiling).

Head poses are ``(T, 3)`` arrays in degrees, columns (pitch, yaw, roll); speech features are
``(T, 6)`` arrays ``[F0, intensity, dF0, d_intensity, ddF0, dd_intensity]`` normalised per
speaker.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

HEAD_DIM = 3


class WobblerParams(NamedTuple):
    r"""Settings of :func:`wobbler` and :func:`speech_gate`.

    Attributes:
        amplitude: per-axis peak amplitude in degrees, (pitch, yaw, roll).
        frequency_hz: per-axis oscillation frequency in Hz, (pitch, yaw, roll).
        gate_threshold: speaker-normalised intensity above which a frame counts as speech
            (intensity is a z-score: speech frames high, pauses low).
        attack_s: time constant (seconds) of the gate rising when speech starts: after
            ``attack_s`` of speech from rest the gate is at $1 - 1/e$.
        release_s: time constant (seconds) of the gate falling when speech stops: after
            ``release_s`` of silence from 1 the gate is at $1/e$.
        frequency_jitter: relative jitter of each axis' frequency, drawn once per utterance
            and axis uniformly in $[-j, j]$: $f = f_0 (1 + u)$, $u \sim U(-j, j)$.
        intensity_column: the column of the speech features holding the intensity.
    """

    amplitude: tuple[float, float, float] = (4.5, 7.5, 2.0)
    frequency_hz: tuple[float, float, float] = (2.2, 0.6, 1.3)
    gate_threshold: float = 0.0
    attack_s: float = 0.15
    release_s: float = 0.4
    frequency_jitter: float = 0.1
    intensity_column: int = 1


DEFAULT_WOBBLER = WobblerParams()
"""The default settings (a module-level constant: NamedTuples are immutable)."""


def _pose(neutral) -> np.ndarray:
    pose = np.asarray(neutral, np.float64)
    if pose.shape not in ((), (HEAD_DIM,)) or not np.all(np.isfinite(pose)):
        raise ValueError(f"neutral must be a finite scalar or ({HEAD_DIM},) pose, got {pose!r}")
    return np.broadcast_to(pose, (HEAD_DIM,))


def still(neutral, lengths: Sequence[int]) -> list[np.ndarray]:
    """A constant ``neutral`` pose (``(3,)`` or scalar), one ``(T_i, 3)`` array per length."""
    pose = _pose(neutral)
    return [np.tile(pose, (int(n), 1)) for n in lengths]


def _smoothing_coefficient(time_constant_s: float, fps: float) -> float:
    r"""One-pole coefficient $\alpha = 1 - e^{-1/(\text{fps}\,\tau)}$ (1: no smoothing)."""
    if time_constant_s < 0:
        raise ValueError(f"time constant must be >= 0 s, got {time_constant_s}")
    if time_constant_s == 0:
        return 1.0
    return float(-np.expm1(-1.0 / (fps * time_constant_s)))


def speech_gate(speech, params: WobblerParams, fps: float = 120.0) -> np.ndarray:
    r"""Smoothed speech activity in $[0, 1]$, one value per frame.

    The raw gate is $g_t = [\text{intensity}_t > \text{threshold}]$. It is smoothed by a causal
    one-pole filter $y_t = y_{t-1} + \alpha_t (g_t - y_{t-1})$, $y_{-1} = 0$, whose
    coefficient $\alpha = 1 - e^{-1/(\text{fps}\,\tau)}$ uses $\tau$ = ``attack_s`` while
    speech is on (the output rises towards 1) and ``release_s`` while it is off (it falls
    towards 0). After $n$ speech frames from rest $y = 1 - e^{-n / (\text{fps}\,\tau_a)}$.

    Args:
        speech: ``(T, Ds)`` speech features of one utterance.
        params: threshold, time constants and the intensity column.
        fps: frame rate.

    Returns:
        ``(T,)`` float64 gate.
    """
    x = np.asarray(speech, np.float64)
    col = params.intensity_column
    if x.ndim != 2 or not -x.shape[1] <= col < x.shape[1]:
        raise ValueError(f"speech must be a (T, D) array with an intensity column {col}")
    raw = x[:, col] > params.gate_threshold
    a_on = _smoothing_coefficient(params.attack_s, fps)
    a_off = _smoothing_coefficient(params.release_s, fps)
    out = np.empty(len(raw))
    # Within a run of constant raw gate the recursion has a closed form:
    # y_n = g + (y_start - g) (1 - alpha)^n, so loop over runs, not frames.
    edges = np.flatnonzero(np.diff(raw)) + 1
    level = 0.0
    for start, stop in zip(np.r_[0, edges], np.r_[edges, len(raw)], strict=True):
        if stop <= start:
            continue
        g = 1.0 if raw[start] else 0.0
        decay = 1.0 - (a_on if raw[start] else a_off)
        n = np.arange(1, stop - start + 1)
        out[start:stop] = g + (level - g) * decay**n
        level = out[stop - 1]
    return out


def wobbler(
    speech_list: Sequence,
    neutral,
    rng: np.random.Generator,
    params: WobblerParams = DEFAULT_WOBBLER,
    fps: float = 120.0,
) -> list[np.ndarray]:
    r"""Procedural head motion: a speech-gated sinusoid per axis about ``neutral``.

    $h_{t,d} = n_d + y_t\, a_d \sin(2\pi f_d t / \text{fps} + \phi_d)$ with the gate $y_t$ of
    :func:`speech_gate`, a phase $\phi_d \sim U[0, 2\pi)$ and a jittered frequency
    $f_d = f^0_d (1 + u_d)$, $u_d \sim U(-j, j)$, both drawn per utterance and axis from
    ``rng`` (phases first, then jitters, utterance by utterance).

    Args:
        speech_list: per-utterance ``(T_i, Ds)`` speech features, normalised per speaker.
        neutral: the rest pose, ``(3,)`` or a scalar, degrees.
        rng: numpy generator for the phases and jitters.
        params: amplitudes, frequencies, gate settings.
        fps: frame rate.

    Returns:
        One ``(T_i, 3)`` float64 array per utterance.
    """
    pose = _pose(neutral)
    amp = np.broadcast_to(np.asarray(params.amplitude, np.float64), (HEAD_DIM,))
    freq = np.broadcast_to(np.asarray(params.frequency_hz, np.float64), (HEAD_DIM,))
    jitter = float(params.frequency_jitter)
    if not 0 <= jitter < 1:
        raise ValueError(f"frequency_jitter must lie in [0, 1), got {jitter}")
    out = []
    for speech in speech_list:
        gate = speech_gate(speech, params, fps)
        phase = rng.uniform(0.0, 2 * np.pi, HEAD_DIM)
        f = freq * (1.0 + rng.uniform(-jitter, jitter, HEAD_DIM))
        t = np.arange(len(gate))[:, None] / fps
        out.append(pose + gate[:, None] * amp * np.sin(2 * np.pi * f * t + phase))
    return out


def derangement(n: int, rng: np.random.Generator) -> np.ndarray:
    """A random permutation without fixed points: ``partner[i] != i`` for every ``i``.

    A cyclic shift of a random order (as :func:`hmjax.eval.cca.mismatched_pairs`); needs
    ``n >= 2``.
    """
    if n < 2:
        raise ValueError(f"a derangement needs at least 2 items, got {n}")
    perm = rng.permutation(n)
    partner = np.empty(n, np.int64)
    partner[perm] = np.roll(perm, 1)
    return partner


def loop_to(x: np.ndarray, length: int) -> np.ndarray:
    """``x`` cut to ``length`` frames, or tiled (looped from its start) when shorter."""
    x = np.asarray(x)
    if length > 0 and len(x) == 0:
        raise ValueError("cannot loop an empty sequence")
    reps = -(-length // len(x)) if len(x) else 0
    return np.tile(x, (reps,) + (1,) * (x.ndim - 1))[:length].copy()


def shuffled(head_list: Sequence, rng: np.random.Generator) -> list[np.ndarray]:
    """For each utterance ``i``, the original motion of another utterance ``j != i``.

    ``j`` runs over a random derangement (each source is used exactly once), and the source
    is cut to ``T_i`` frames or looped when shorter (:func:`loop_to`).

    Raises:
        ValueError: fewer than 2 utterances.
    """
    heads = [np.asarray(h) for h in head_list]
    if len(heads) < 2:
        raise ValueError(f"shuffled motion needs at least 2 utterances, got {len(heads)}")
    partner = derangement(len(heads), rng)
    return [loop_to(heads[j], len(h)) for h, j in zip(heads, partner, strict=True)]


def original(head_list: Sequence) -> list[np.ndarray]:
    """Copies of the recorded motion (the ceiling a model is compared with)."""
    return [np.array(h, copy=True) for h in head_list]


__all__ = [
    "DEFAULT_WOBBLER",
    "WobblerParams",
    "derangement",
    "loop_to",
    "original",
    "shuffled",
    "speech_gate",
    "still",
    "wobbler",
]
