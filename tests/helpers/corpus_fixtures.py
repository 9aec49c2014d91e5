"""Writers for test fixtures: synthetic speech, IEMOCAP release layout, folder corpora.

Everything is written by the tests into ``tmp_path``; nothing here is shipped data.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import soundfile

SR = 16000


def harmonic(f0, duration_s: float, sr: int = SR, *, amplitude: float = 0.3, seed: int = 0):
    """A 5-harmonic voiced signal whose F0 follows ``f0(t)`` (Hz; callable or constant).

    Returns the waveform and the instantaneous F0 function, the oracle for Praat.
    """
    f0_fn = f0 if callable(f0) else (lambda t, c=float(f0): np.full_like(t, c))
    t = np.arange(int(round(duration_s * sr))) / sr
    phase = 2 * np.pi * np.cumsum(f0_fn(t)) / sr
    x = sum(amplitude / k * np.sin(k * phase) for k in range(1, 6))
    x = x + np.random.default_rng(seed).normal(0.0, 1e-3, t.size)
    return x, f0_fn


def vibrato(f0: float, depth: float = 0.02, rate_hz: float = 5.0):
    """F0 contour ``f0 (1 + depth sin(2 pi rate t))``."""
    return lambda t: f0 * (1.0 + depth * np.sin(2 * np.pi * rate_hz * t))


def write_wav(path: Path, x: np.ndarray, sr: int = SR) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    soundfile.write(str(path), np.asarray(x), sr, subtype="PCM_16")
    return path


def head_curves(num_frames: int, fps: float = 120.0) -> np.ndarray:
    """(T, 3) smooth known (pitch, yaw, roll) degrees."""
    t = np.arange(num_frames) / fps
    return np.stack(
        [5 * np.sin(2 * np.pi * 0.7 * t), 10 * np.sin(2 * np.pi * 0.3 * t + 1), 2 * t - 1], axis=1
    )


def write_mocap_head(path: Path, angles: np.ndarray, first_frame: int = 1000, drop=()) -> Path:
    """An IEMOCAP MOCAP_head file: two header lines, ``Frame Time pitch roll yaw tra_x ...``.

    ``angles`` are (pitch, yaw, roll); rows in ``drop`` are left out (frame numbers skip).
    NaN angles are written as ``NaN`` (dropped markers).
    """
    path.parent.mkdir(parents=True, exist_ok=True)
    lines = ["Frame# Time pitch roll yaw tra_x tra_y tra_z", "deg deg deg mm mm mm"]
    for i, (p, y, r) in enumerate(angles):
        if i in drop:
            continue
        frame = first_frame + i
        lines.append(f"{frame} {frame / 120:.4f} {p:.6f} {r:.6f} {y:.6f} 1.0 2.0 3.0")
    path.write_text("\n".join(lines) + "\n")
    return path


def write_wdseg(path: Path, words: list[tuple[str, int, int]], total: int = -925513) -> Path:
    """A ForcedAlignment .wdseg: header, ``SFrm EFrm SegAScr Word`` rows, Total score line."""
    path.parent.mkdir(parents=True, exist_ok=True)
    lines = [" SFrm  EFrm    SegAScr Word"]
    for word, s, e in words:
        lines.append(f"{s:5d} {e:5d} {-1000 * (e - s + 1):10d} {word}")
    lines.append(f" Total score:    {total}")
    path.write_text("\n".join(lines) + "\n")
    return path


# One row per utterance of the IEMOCAP fixture:
# (session, dialog, utt id, duration s, what the test expects)
IEMOCAP_UTTERANCES = [
    (1, "Ses01F_impro01", "Ses01F_impro01_F000", 0.8, "kept"),
    (1, "Ses01F_impro01", "Ses01F_impro01_M000", 0.7, "not the marker wearer"),
    (1, "Ses01F_impro01", "Ses01F_impro01_F001", 0.9, "kept, marker gap filled"),
    (1, "Ses01F_impro01", "Ses01F_impro01_F002", 0.9, "motion gap too long"),
    (1, "Ses01F_impro01", "Ses01F_impro01_F003", 0.7, "on the exclusion list"),
    (1, "Ses01M_script01_1", "Ses01M_script01_1_M000", 0.8, "kept"),
    (1, "Ses01M_script01_1", "Ses01M_script01_1_F000", 0.7, "not the marker wearer"),
    (1, "Ses01M_script01_1", "Ses01M_script01_1_M001", 0.7, "no words in the forced alignment"),
    (1, "Ses01M_script01_1", "Ses01M_script01_1_M002", 0.7, "missing file"),
    (1, "Ses01M_script01_1", "Ses01M_script01_1_M003", 0.7, "audio is all zeros"),
    (1, "Ses01M_script01_1", "Ses01M_script01_1_M004", 0.7, "no valid head-motion frame"),
    (1, "Ses01M_script01_1", "Ses01M_script01_1_M005", 0.7, "length mismatch"),
    (1, "Ses01M_script01_1", "Ses01M_script01_1_M006", 0.7, "kept, trimmed"),
    (1, "Ses01M_script01_1", "Ses01M_script01_1_M007", 0.7, "unreadable audio"),
    (1, "Ses01M_script01_1", "Ses01M_script01_1_M008", 0.7, "empty audio"),
    (2, "Ses02F_impro02", "Ses02F_impro02_F000", 0.8, "kept"),
]
EMOTIONS = {
    "Ses01F_impro01_F000": "neu",
    "Ses01M_script01_1_M000": "ang",
    "Ses02F_impro02_F000": "sad",
}
OVERLAPPED = ["Ses01F_impro01_F003"]
WDSEG_WORDS = [
    ("<s>", 0, 9),
    ("EXCUSE", 10, 34),
    ("<sil>", 35, 39),
    ("++BREATH++", 40, 44),
    ("ME(2)", 45, 60),
    ("++noise++", 61, 62),
    ("</s>", 63, 69),
]
EXPECTED_WORDS = [("EXCUSE", 0.10, 0.35), ("ME", 0.45, 0.61)]


def write_iemocap(root: Path) -> Path:
    """A tiny IEMOCAP release in the official layout (see IEMOCAP_UTTERANCES)."""
    starts: dict[str, float] = {}
    dialogs: dict[tuple[int, str], list[str]] = {}
    for i, (session, dialog, utt, duration, expect) in enumerate(IEMOCAP_UTTERANCES):
        dialogs.setdefault((session, dialog), []).append(utt)
        base = root / f"Session{session}" / "sentences"
        wav = base / "wav" / dialog / f"{utt}.wav"
        mocap = base / "MOCAP_head" / dialog / f"{utt}.txt"
        wdseg = base / "ForcedAlignment" / dialog / f"{utt}.wdseg"
        x, _ = harmonic(110.0 + 10 * i, duration, seed=i)
        num_frames = int(round(duration * 120))
        angles = head_curves(num_frames)
        drop = ()
        if expect == "kept, marker gap filled":
            angles[40:46] = np.nan  # 6 NaN frames ...
            drop = range(46, 52)  # ... and 6 rows missing: a 0.1 s gap
        elif expect == "motion gap too long":
            angles[30:90] = np.nan  # 0.5 s
        elif expect == "no valid head-motion frame":
            angles[:] = np.nan
        elif expect == "length mismatch":
            angles = head_curves(num_frames + 36)  # 0.3 s longer
        elif expect == "kept, trimmed":
            angles = head_curves(num_frames + 6)  # 0.05 s longer: trimmed to the audio
        if expect == "audio is all zeros":
            x = np.zeros_like(x)
        if expect == "missing file":
            pass  # the transcription refers to a wav that is not there
        elif expect == "unreadable audio":
            wav.parent.mkdir(parents=True, exist_ok=True)
            wav.write_bytes(b"RIFF\x00\x00 this is not a wave file at all")
        elif expect == "empty audio":
            write_wav(wav, np.zeros(0))
        else:
            write_wav(wav, x)
        write_mocap_head(mocap, angles, first_frame=1000 + 200 * i, drop=drop)
        words = [] if expect == "no words in the forced alignment" else WDSEG_WORDS
        write_wdseg(wdseg, [("<s>", 0, 20), ("</s>", 21, 60)] if not words else words)
        starts[utt] = 5.0 + 3.0 * i
    for (session, dialog), utts in dialogs.items():
        sdir = root / f"Session{session}" / "dialog"
        (sdir / "transcriptions").mkdir(parents=True, exist_ok=True)
        (sdir / "EmoEvaluation").mkdir(parents=True, exist_ok=True)
        lines = []
        for utt in utts:
            s = starts[utt]
            lines.append(f"{utt} [{s:08.4f}-{s + 0.8:08.4f}]: Excuse me.")
        (sdir / "transcriptions" / f"{dialog}.txt").write_text("\n".join(lines) + "\n")
        emo = ["% [START_TIME - END_TIME] TURN_NAME EMOTION [V, A, D]", ""]
        for utt in utts:
            if utt in EMOTIONS:
                s = starts[utt]
                emo += [
                    f"[{s:.4f} - {s + 0.8:.4f}]\t{utt}\t{EMOTIONS[utt]}\t[2.5000, 2.5000, 2.5000]",
                    "C-E1:\tNeutral;\t()",
                    "A-E3:\tval 3; act 2; dom  2;\t()",
                    "",
                ]
        (sdir / "EmoEvaluation" / f"{dialog}.txt").write_text("\n".join(emo) + "\n")
    # A sentence wav no transcription mentions: must be reported, not silently ignored.
    write_wav(
        root / "Session2" / "sentences" / "wav" / "Ses02F_impro02" / "Ses02F_impro02_F099.wav",
        harmonic(150.0, 0.5)[0],
    )
    return root


def write_headpose_csv(path: Path, angles: np.ndarray, fps: float = 25.0, face=None) -> Path:
    """A real-clips style CSV: frame,time_s,face_found,pitch_deg,yaw_deg,roll_deg,tx,ty,tz."""
    n = angles.shape[0]
    face = np.ones(n, dtype=int) if face is None else np.asarray(face)
    rows = ["frame,time_s,face_found,pitch_deg,yaw_deg,roll_deg,tx,ty,tz"]
    for i in range(n):
        p, y, r = angles[i] if face[i] else (np.nan,) * 3
        rows.append(f"{i},{i / fps:.4f},{face[i]},{p:.6f},{y:.6f},{r:.6f},0,0,-25")
    path.write_text("\n".join(rows) + "\n")
    return path


def write_bvh(path: Path, joints: dict[str, list[str]], data: np.ndarray, frame_time: float):
    """A BVH with a Hips root (with position channels) and a chain of the given joints."""
    lines = [
        "HIERARCHY",
        "ROOT Hips",
        "{",
        "  OFFSET 0 0 0",
        "  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation",
    ]
    depth = 1
    for name, channels in joints.items():
        pad = "  " * depth
        lines += [
            f"{pad}JOINT {name}",
            f"{pad}{{",
            f"{pad}  OFFSET 0 10 0",
            f"{pad}  CHANNELS {len(channels)} {' '.join(channels)}",
        ]
        depth += 1
    pad = "  " * depth
    lines += [f"{pad}End Site", f"{pad}{{", f"{pad}  OFFSET 0 5 0", f"{pad}}}"]
    for d in range(depth - 1, -1, -1):
        lines.append("  " * d + "}")
    lines += ["MOTION", f"Frames: {data.shape[0]}", f"Frame Time: {frame_time:.8f}"]
    lines += [" ".join(f"{v:.6f}" for v in row) for row in data]
    path.write_text("\n".join(lines) + "\n")
    return path


SENTENCES = (
    "we should really go home now",
    "I told you about the party last night",
    "that is not what I meant at all",
    "she never answers her phone on time",
    "can you believe how cold it was today",
    "maybe we could talk about it later",
    "the train leaves in ten minutes",
    "I am so happy you came back",
    "nobody knows where the keys are",
    "let me think about that for a second",
    "he said the meeting was cancelled",
    "why would anyone do something like that",
)


def spoken(text: str, f0: float, seed: int, *, lead_s: float = 0.25, sr: int = SR):
    """Voiced audio with one syllable-like burst per word of ``text`` and short pauses.

    Returns ``(waveform, words)`` with ``words`` the ``(word, start_s, end_s)`` intervals, the
    word timing a forced alignment would give.
    """
    rng = np.random.default_rng(seed)
    words, t = [], lead_s
    for word in text.split():
        length = 0.18 + 0.05 * len(word) ** 0.5 + rng.uniform(0.0, 0.08)
        words.append((word, t, t + length))
        t += length + rng.uniform(0.04, 0.14)
    duration = t + lead_s
    x, _ = harmonic(vibrato(f0 * rng.uniform(0.9, 1.1), 0.06, rng.uniform(2, 5)), duration, sr)
    times = np.arange(x.size) / sr
    envelope = np.full(x.size, 0.01)
    for _, start, end in words:
        inside = (times >= start) & (times < end)
        envelope[inside] = np.sin(np.pi * (times[inside] - start) / (end - start)) ** 0.5
    return x * envelope + rng.normal(0.0, 1e-3, x.size), words


def write_iemocap_sessions(root: Path, *, per_speaker: int = 6, sessions: int = 5) -> Path:
    """An IEMOCAP release (official layout, as :func:`write_iemocap`) big enough for the
    protocol: ``sessions`` sessions, each with an impro dialog the female wears the markers
    in and a script dialog of the male, ``per_speaker`` utterances of the wearer (plus one
    of the other actor, excluded) with words, emotions and head motion."""
    k = 0
    for s in range(1, sessions + 1):
        for wearer, kind in (("F", "impro01"), ("M", "script01_1")):
            dialog = f"Ses{s:02d}{wearer}_{kind}"
            other = "M" if wearer == "F" else "F"
            utts = [f"{dialog}_{wearer}{i:03d}" for i in range(per_speaker)]
            utts.append(f"{dialog}_{other}000")  # not the marker wearer: excluded
            base = root / f"Session{s}" / "sentences"
            transcript, emo, clock = [], [], 3.0
            for utt in utts:
                text = SENTENCES[k % len(SENTENCES)]
                f0 = 200.0 if utt.rsplit("_", 1)[1][0] == "F" else 115.0
                x, words = spoken(text, f0 + 4 * s, seed=k)
                write_wav(base / "wav" / dialog / f"{utt}.wav", x)
                num_frames = int(round(x.size / SR * 120))
                angles = head_curves(num_frames) + np.random.default_rng(k).normal(0, 0.3, 3)
                write_mocap_head(base / "MOCAP_head" / dialog / f"{utt}.txt", angles)
                frames = [("<s>", 0, int(words[0][1] * 100) - 1)]
                frames += [(w.upper(), int(a * 100), int(b * 100) - 1) for w, a, b in words]
                write_wdseg(base / "ForcedAlignment" / dialog / f"{utt}.wdseg", frames)
                end = clock + x.size / SR
                transcript.append(f"{utt} [{clock:08.4f}-{end:08.4f}]: {text.capitalize()}.")
                emotion = ("neu", "hap", "ang", "sad")[k % 4]
                emo += [
                    f"[{clock:.4f} - {end:.4f}]\t{utt}\t{emotion}\t[2.5000, 3.0000, 2.0000]",
                    "",
                ]
                clock, k = end + 1.0, k + 1
            sdir = root / f"Session{s}" / "dialog"
            (sdir / "transcriptions").mkdir(parents=True, exist_ok=True)
            (sdir / "EmoEvaluation").mkdir(parents=True, exist_ok=True)
            (sdir / "transcriptions" / f"{dialog}.txt").write_text("\n".join(transcript) + "\n")
            head = "% [START_TIME - END_TIME] TURN_NAME EMOTION [V, A, D]\n\n"
            (sdir / "EmoEvaluation" / f"{dialog}.txt").write_text(head + "\n".join(emo) + "\n")
    return root
