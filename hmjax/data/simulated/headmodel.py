"""SIMULATED head motion driven by measured prosody (the generator of the demo corpus).

This is not a model of the paper and not a jDBN: it is a hand-written stochastic model, so
that the model under test (the jDBN) is never the data generator. Its only speech inputs
are the Praat measures of the generated audio, :func:`hmjax.data.features.prosody` output
(interpolated F0 in Hz, voicing, intensity in dB, on the 120 fps grid), plus the speaker's
style (:class:`HeadStyle`), an emotion-dependent energy factor and a random generator.

Angles are degrees (pitch, yaw, roll) at 120 fps, frame ``t`` at ``t / 120`` s. Let
$D$ delay by ``style.lag_s`` (0.05-0.10 s in the demo) and $H_{f,\\zeta}$ be the damped
second-order response $\\ddot x + 2\\zeta\\omega\\dot x + \\omega^2 x = \\omega^2 u$,
$\\omega = 2\\pi f$ (bilinear transform, :func:`second_order`); delay plus response put
the motion 100-300 ms after its cause in the speech. $E$ is the emotion energy (neutral 1,
happy 1.3, angry 1.6, sad 0.6) and $g$ the speaker's gains (:class:`HeadStyle`).

1. **Measures.** Speech activity $a_t$: intensity above
   $\\max(I_{5\\%} + 12, I_{95\\%} - 22)$ dB (the 5th percentile is the room-noise
   floor), closed over 60 ms gaps. F0 level $s_t = 12\\log_2(F0_t / \\mathrm{median}_v F0)$
   semitones (median over voiced frames $v_t$), smoothed over 50 ms; prominence
   $\\pi_t = s_t - \\bar s_t$ against its 0.8 s moving average; loudness
   $\\ell_t = a_t (I_t - \\mathrm{median}_a I) / 6$.
2. **Nods (pitch).** Score $p_t = a_t v_t(\\max(\\pi_t - 0.5, 0) + 0.5\\max(\\ell_t, 0))$:
   high on emphasised, louder, higher syllables. Events are its local maxima above 0.6
   (at least 250 ms apart) and fast F0 rises ($\\dot s > 12$ st/s, 300 ms apart). Each
   event adds a 200 ms raised-cosine pulse of height $\\pm g_{nod} E \\min(p, 3) \\cdot
   \\mathrm{LogNormal}(0, 0.3)$ (90 % downward: pitch > 0 is chin down, as in
   :mod:`hmjax.data.formats.bvh`); the pulses plus a continuous term
   $0.8\\, g_{nod} E\\, \\overline{p}_{100\\,ms}$ form the drive $u$.
   Pitch $= H_{2.2, 0.45}(D\\,u)$: an underdamped nod with a rebound.
3. **Turns and drift (yaw).** Phrase boundaries are the first speech onset and each
   onset after a pause of >= 150 ms. At each, the yaw target becomes
   $0.7 \\cdot \\text{previous} + \\mathcal N(0, (g_{turn} E)^2)$ (after the delay);
   an Ornstein-Uhlenbeck drift ($\\tau$ = 2.5 s, std $0.4\\, g_{turn}$) is added and the sum
   goes through $H_{1.0, 0.8}$.
4. **Roll.** $H_{1.5, 0.7}(D\\, g_{roll} E\\, s)$: the head tilts with the F0 level (the
   sign of $g_{roll}$ is the speaker's).
5. **Noise and offsets.** AR(2) noise on each angle (poles 0.985 and 0.9, std
   $\\sigma_{noise} \\sqrt E$), then the speaker's rest posture plus a per-utterance
   $\\mathcal N(0, 1)$ offset per angle.
6. **Speed limit.** If the peak angular speed (norm over the three angles) exceeds
   ``max_speed`` (90 deg/s), the utterance's motion is scaled about its first frame to
   meet it.

Nothing else of the speech is used: no hidden emphasis or phrase labels. The demo summary
reports the resulting per-utterance std (a few degrees) and peak speeds, and the coupling
that CCA recovers (:mod:`hmjax.data.simulated.coupling`).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from scipy.ndimage import binary_closing, uniform_filter1d
from scipy.signal import bilinear, lfilter

from hmjax.data.formats.motion import HEAD_FPS as FPS

__all__ = ["HeadStyle", "second_order", "simulate_head"]


class HeadStyle(NamedTuple):
    """Speaker-specific head-motion style (degrees, seconds).

    Attributes:
        nod_gain: pitch-angle nod height per unit prominence.
        turn_gain: std of the yaw jump at a phrase boundary.
        roll_gain: roll per semitone of F0 level.
        noise_std: std of the AR noise of each angle.
        lag_s: pure delay from speech to motion (the second-order response adds more).
        offsets: (pitch, yaw, roll) rest posture.
    """

    nod_gain: float
    turn_gain: float
    roll_gain: float
    noise_std: float
    lag_s: float
    offsets: tuple[float, float, float]


def second_order(u: np.ndarray, freq_hz: float, damping: float, fps: float = FPS) -> np.ndarray:
    """Damped second-order low-pass response of ``u`` (unit DC gain), bilinear transform.

    $\\ddot x + 2\\zeta\\omega\\dot x + \\omega^2 x = \\omega^2 u$ with $\\omega = 2\\pi f$;
    the initial state is at rest at ``u[0]``.
    """
    w = 2.0 * np.pi * freq_hz
    b, a = bilinear([w * w], [1.0, 2.0 * damping * w, w * w], fs=fps)
    u = np.asarray(u, float)
    return lfilter(b, a, u - u[0]) + u[0]


def _delay(x: np.ndarray, frames: int) -> np.ndarray:
    if frames <= 0:
        return x
    return np.concatenate([np.full(frames, x[0]), x[:-frames]])


def _activity(intensity_db: np.ndarray) -> np.ndarray:
    floor, top = np.percentile(intensity_db, [5, 95])
    active = intensity_db > max(floor + 12.0, top - 22.0)
    return binary_closing(active, structure=np.ones(int(0.06 * FPS) | 1))


def _boundaries(active: np.ndarray, min_pause_s: float = 0.15) -> list[int]:
    """Frames where speech resumes after a pause of at least ``min_pause_s`` (and the onset)."""
    idx = np.flatnonzero(active)
    if idx.size == 0:
        return []
    out = [int(idx[0])]
    gaps = np.flatnonzero(np.diff(idx) > min_pause_s * FPS)
    out += [int(idx[g + 1]) for g in gaps]
    return out


def _peaks(score: np.ndarray, threshold: float, refractory: int) -> list[int]:
    """Local maxima above ``threshold``, greedily keeping the highest, ``refractory`` apart."""
    inner = (score[1:-1] > threshold) & (score[1:-1] >= score[:-2]) & (score[1:-1] > score[2:])
    cand = np.flatnonzero(inner) + 1
    kept: list[int] = []
    for i in cand[np.argsort(-score[cand], kind="stable")]:
        if all(abs(int(i) - k) >= refractory for k in kept):
            kept.append(int(i))
    return sorted(kept)


def _ar2_noise(rng: np.random.Generator, n: int, std: float) -> np.ndarray:
    p1, p2 = 0.985, 0.9
    a = [1.0, -(p1 + p2), p1 * p2]
    burn = int(2 * FPS)
    x = lfilter([1.0], a, rng.standard_normal(n + burn))[burn:]
    return std * x / max(float(np.std(x)), 1e-9)


def simulate_head(
    measures: dict[str, np.ndarray],
    style: HeadStyle,
    energy: float,
    rng: np.random.Generator,
    *,
    max_speed: float = 90.0,
) -> np.ndarray:
    """(T, 3) head angles (pitch, yaw, roll) in degrees from measured prosody (see module).

    Args:
        measures: :func:`hmjax.data.features.prosody` output of the audio (``f0_hz``,
            ``intensity_db``, ``voiced``, length T).
        style: the speaker's style.
        energy: emotion-dependent motion energy (1 for neutral).
        rng: random generator (nod sizes, turns, drift, noise).
        max_speed: peak angular speed allowed, deg/s.
    """
    f0 = np.asarray(measures["f0_hz"], float)
    intensity = np.asarray(measures["intensity_db"], float)
    voiced = np.asarray(measures["voiced"], bool)
    n = f0.size
    lag = int(round(style.lag_s * FPS))
    active = _activity(intensity)
    ref = np.median(f0[voiced]) if voiced.any() else np.median(f0)
    semis = uniform_filter1d(12.0 * np.log2(np.maximum(f0, 1.0) / ref), int(0.05 * FPS))
    loud = active * (intensity - (np.median(intensity[active]) if active.any() else 0.0)) / 6.0
    # prominence: F0 above its local (0.8 s) baseline, as an emphasised word stands out
    local = semis - uniform_filter1d(semis, int(0.8 * FPS))

    # 2. nods: prominences (F0 peaks, loud syllables) and F0 rises -> pulses -> 2nd order
    score = active * voiced * (np.maximum(local - 0.5, 0.0) + 0.5 * np.maximum(loud, 0.0))
    events = _peaks(score, 0.6, int(0.25 * FPS))
    slope = np.gradient(semis) * FPS
    rises = _peaks(active * voiced * np.maximum(slope - 12.0, 0.0) / 12.0, 0.5, int(0.3 * FPS))
    drive = 0.8 * style.nod_gain * energy * uniform_filter1d(score, int(0.1 * FPS))
    pulse = np.hanning(int(0.2 * FPS) + 2)[1:-1]  # a smooth 200 ms push
    for i in sorted(set(events) | set(rises)):
        strength = min(max(score[i], 0.5 * (slope[i] - 12.0) / 12.0 + 0.5), 3.0)
        sign = 1.0 if rng.random() < 0.9 else -1.0  # pitch > 0: chin down
        height = sign * style.nod_gain * energy * strength * rng.lognormal(0.0, 0.3)
        seg = drive[i : i + pulse.size]
        seg += height * pulse[: seg.size]
    pitch = second_order(_delay(drive, lag), 2.2, 0.45)

    # 3. yaw: jumps of the target at phrase boundaries, OU drift, through a slow response
    target = np.zeros(n)
    level = 0.0
    for b in _boundaries(active):
        level = 0.7 * level + rng.normal(0.0, style.turn_gain * energy)
        target[min(n - 1, b + lag) :] = level
    tau = 2.5 * FPS
    drift = lfilter([1.0], [1.0, -(1 - 1 / tau)], rng.standard_normal(n))
    drift *= 0.4 * style.turn_gain / max(float(np.std(drift)), 1e-9) if n > 1 else 0.0
    yaw = second_order(target + drift, 1.0, 0.8)

    # 4. roll follows the F0 level
    roll = second_order(_delay(style.roll_gain * energy * semis, lag), 1.5, 0.7)

    dynamic = np.stack([pitch, yaw, roll], axis=1)
    noise_std = style.noise_std * np.sqrt(energy)
    dynamic += np.stack([_ar2_noise(rng, n, noise_std) for _ in range(3)], axis=1)
    # 6. biomechanical speed limit
    if n > 2:
        speed = float(np.max(np.linalg.norm(np.diff(dynamic, axis=0), axis=1)) * FPS)
        if speed > max_speed:
            dynamic = dynamic[0] + (dynamic - dynamic[0]) * (max_speed / speed)
    offsets = np.asarray(style.offsets, float) + rng.normal(0.0, 1.0, 3)
    return dynamic + offsets
