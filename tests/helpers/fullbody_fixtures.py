"""Writers of small full-body corpora in the published layouts of BEAT, GENEA 2023, ZEGGS and
BEAT2, for the reader tests and the protocol's quick experiment.

Each corpus has a few long takes of real English sentences, voiced audio (silence in the
pauses), a full-body skeleton whose torso turns and bends while the head moves by a known
rotation relative to the torso (:func:`head_in_torso`, the oracle of the head readers),
and one or two deliberately bad items. Each writer returns a :class:`Fixture`: the root,
the utterances the reader must keep and the exclusions it must report (reason fragment ->
count). Everything is written into a test's temporary folder; nothing here is shipped.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import NamedTuple

import numpy as np
from praatio import textgrid
from scipy.spatial.transform import Rotation

from helpers.corpus_fixtures import SR, harmonic, vibrato, write_wav

# Real English sentences (the parallel corpus speaks them with espeak-ng).
SENTENCES = [
    "the weather was lovely this morning so we walked to the park",
    "my sister bought a new bicycle last week",
    "we should meet again before the summer holiday",
    "please remember to close the window when you leave",
    "the train was late because of the snow",
    "i think the music at the concert was wonderful",
    "he told me a funny story about his first job",
    "they are building a small house near the river",
    "could you pass me the salt and the pepper",
    "the children played football until it got dark",
    "she reads a book every evening before bed",
    "our teacher gave us a difficult question today",
    "the coffee in this little shop is very good",
    "we watched an old film about a famous sailor",
    "my grandfather grows tomatoes in his garden",
    "the museum opens at ten on sunday morning",
    "i forgot my umbrella and got completely wet",
    "they moved to a bigger city for a new job",
    "the baker sells fresh bread early every day",
    "please write your name at the top of the page",
    "the dog ran across the field after the ball",
    "we need more chairs for the meeting tomorrow",
    "the mountain road was narrow and very steep",
    "she painted the kitchen a bright yellow colour",
    "he always walks to work when the sun is shining",
    "the library has many books about ancient history",
    "i would like a cup of tea with some milk",
    "the market is busy on saturday afternoons",
]
WORD_GAP_S = 0.04  # between the words of a sentence: no pause to cut at
SENTENCE_PAUSE_S = 0.7  # between sentences: an utterance boundary (pause_s = 0.5)
LEAD_S = 0.6  # silence before the first and after the last word of a take


class Fixture(NamedTuple):
    """A written corpus: its root, how many utterances the reader keeps, and the
    exclusions it reports as ``{reason fragment: count}``."""

    root: Path
    kept: int
    excluded: dict[str, int]


class TakeText(NamedTuple):
    """A take's words ``(word, start_s, end_s)``, its duration and its sentence spans."""

    words: list[tuple[str, float, float]]
    duration_s: float
    sentences: list[tuple[float, float]]


def head_in_torso(t: np.ndarray) -> np.ndarray:
    """(T, 3) known head rotation in the torso's frame, (pitch, yaw, roll) degrees."""
    t = np.asarray(t, dtype=np.float64)
    return np.stack(
        [
            6.0 * np.sin(2 * np.pi * 0.40 * t),
            12.0 * np.sin(2 * np.pi * 0.23 * t + 1.0),
            4.0 * np.sin(2 * np.pi * 0.31 * t + 2.0),
        ],
        axis=1,
    )


def angles_rotation(angles: np.ndarray) -> Rotation:
    """hmjax (pitch, yaw, roll) degrees -> rotation ``Rz(roll) Ry(yaw) Rx(pitch)``."""
    a = np.asarray(angles, dtype=np.float64)
    return Rotation.from_euler("ZYX", a[:, [2, 1, 0]], degrees=True)


def _about(axis: str, degrees: np.ndarray) -> Rotation:
    """Rotations about one axis, one per angle."""
    return Rotation.from_euler(axis, np.asarray(degrees, dtype=np.float64)[:, None], degrees=True)


def torso_motion(t: np.ndarray) -> tuple[Rotation, Rotation, np.ndarray]:
    """Body motion that is not head motion: the hips turn (yaw up to 25 deg) and sway,
    the lower spine bends. Returns (hips rotation, spine rotation, hips position cm)."""
    t = np.asarray(t, dtype=np.float64)
    hips = Rotation.from_euler(
        "YXZ", np.stack([25 * np.sin(2 * np.pi * 0.07 * t), 3 * np.sin(t), 0 * t], 1), degrees=True
    )
    spine = Rotation.from_euler(
        "XZY",
        np.stack([8 * np.sin(2 * np.pi * 0.15 * t), 5 * np.cos(0.9 * t), 0 * t], 1),
        degrees=True,
    )
    position = np.stack([3 * np.sin(0.5 * t), 95 + 0 * t, 2 * np.cos(0.4 * t)], axis=1)
    return hips, spine, position


def take_text(
    sentences: Sequence[str], *, pauses: Sequence[float] | None = None, rng_seed: int = 0
) -> TakeText:
    """Word intervals of a take reading ``sentences`` one after another.

    Word length grows with its letters (0.22-0.48 s); ``pauses[i]`` is the silence between
    sentences i and i+1 (default :data:`SENTENCE_PAUSE_S`); :data:`LEAD_S` of silence
    before the first and after the last word.
    """
    rng = np.random.default_rng(rng_seed)
    words, spans, t = [], [], LEAD_S
    for i, sentence in enumerate(sentences):
        first = t
        for word in sentence.split():
            length = float(np.clip(0.16 + 0.045 * len(word) + rng.uniform(0, 0.04), 0.22, 0.48))
            words.append((word, round(t, 4), round(t + length, 4)))
            t += length + WORD_GAP_S
        t -= WORD_GAP_S
        spans.append((first, t))
        if i + 1 < len(sentences):
            t += SENTENCE_PAUSE_S if pauses is None else pauses[i]
    return TakeText(words, round(t + LEAD_S, 4), spans)


def voiced_take(text: TakeText, f0: float, sr: int = SR, seed: int = 0) -> np.ndarray:
    """Audio of a take: a voiced harmonic signal in each word, digital silence between."""
    x = np.zeros(int(round(text.duration_s * sr)))
    for i, (_, start, end) in enumerate(text.words):
        a, b = int(round(start * sr)), int(round(end * sr))
        voiced, _ = harmonic(vibrato(f0 * (1 + 0.04 * np.sin(i))), (b - a) / sr, sr, seed=seed + i)
        ramp = np.minimum(1.0, np.minimum(np.arange(b - a), np.arange(b - a)[::-1]) / (0.005 * sr))
        x[a:b] = voiced[: b - a] * ramp
    return x


def write_word_textgrid(path: Path, text: TakeText, *, phones: bool = True) -> Path:
    """A long-format TextGrid with a ``words`` tier (and a ``phones`` tier, as the Montreal
    Forced Aligner writes them: each word split into two phone-like halves)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    grid = textgrid.Textgrid()
    entries = [(s, e, w) for w, s, e in text.words]
    grid.addTier(textgrid.IntervalTier("words", entries, 0.0, text.duration_s))
    if phones:
        halves = []
        for s, e, w in entries:
            m = round((s + e) / 2, 4)
            halves += [(s, m, w[:1].upper()), (m, e, w[1:2].upper() or "AH")]
        grid.addTier(textgrid.IntervalTier("phones", halves, 0.0, text.duration_s))
    grid.save(str(path), format="long_textgrid", includeBlankSpaces=True)
    return path


def write_tsv(path: Path, rows: Sequence[tuple[float, float, str]]) -> Path:
    """A GENEA transcript: ``start<TAB>end<TAB>text`` per line, no header."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("".join(f"{s:.3f}\t{e:.3f}\t{w}\n" for s, e, w in rows))
    return path


# ---- BVH ---------------------------------------------------------------------------------


class Joint(NamedTuple):
    name: str
    parent: str | None
    offset: tuple[float, float, float]


def skeleton(names: dict[str, str]) -> list[Joint]:
    """A full-body, Y-up skeleton facing +Z (the actor's left is +X), in centimetres.

    ``names`` maps the generic roles (``hips``, ``spine``, ``spine1`` ... ``head``,
    ``l_shoulder`` ...) to the release's joint names; roles missing from it are left out.
    """
    chain = [
        ("hips", None, (0, 0, 0)),
        ("spine", "hips", (0, 10, 0)),
        ("spine1", "spine", (0, 10, 0)),
        ("spine2", "spine1", (0, 10, 0)),
        ("spine3", "spine2", (0, 10, 0)),
        ("neck", "spine3", (0, 12, 0)),
        ("neck1", "neck", (0, 4, 0)),
        ("head", "neck1", (0, 6, 1)),
        ("head_end", "head", (0, 16, 0)),
        ("l_shoulder", "spine3", (4, 9, 0)),
        ("l_arm", "l_shoulder", (14, 0, 0)),
        ("l_forearm", "l_arm", (28, 0, 0)),
        ("l_hand", "l_forearm", (25, 0, 0)),
        ("r_shoulder", "spine3", (-4, 9, 0)),
        ("r_arm", "r_shoulder", (-14, 0, 0)),
        ("r_forearm", "r_arm", (-28, 0, 0)),
        ("r_hand", "r_forearm", (-25, 0, 0)),
        ("l_upleg", "hips", (9, -4, 0)),
        ("l_leg", "l_upleg", (0, -42, 0)),
        ("l_foot", "l_leg", (0, -40, 0)),
        ("l_toe", "l_foot", (0, -6, 13)),
        ("r_upleg", "hips", (-9, -4, 0)),
        ("r_leg", "r_upleg", (0, -42, 0)),
        ("r_foot", "r_leg", (0, -40, 0)),
        ("r_toe", "r_foot", (0, -6, 13)),
    ]
    out = []
    for role, parent, offset in chain:
        if role not in names:
            continue
        while parent is not None and parent not in names:  # e.g. no neck1: head on neck
            parent = next(p for r, p, _ in chain if r == parent)
        out.append(Joint(names[role], names[parent] if parent else None, offset))
    return out


def body_rotations(
    joints: Sequence[Joint], names: dict[str, str], t: np.ndarray, *, mirror: bool = False
) -> dict[str, Rotation]:
    """Local rotations of every joint: torso motion on hips and spine, arm swings, and the
    known head rotation in the torso's frame shared by the first neck joint and the head:
    ``R_neck R_head = head_in_torso`` (the joints between them stay at rest), so the head
    in the frame of the upper spine (the neck's parent) is :func:`head_in_torso`, while the
    head joint's own local rotation is not. ``mirror`` negates its yaw and roll."""
    hips, spine, _ = torso_motion(t)
    head = head_in_torso(t)
    if mirror:
        head = head * np.array([1.0, -1.0, -1.0])
    neck = _about("X", 4 * np.sin(2 * np.pi * 0.5 * t)) * _about("Y", 3 * np.cos(t))
    rest = Rotation.identity(t.size)
    by_role = {
        "hips": hips,
        "spine": spine,
        "neck": neck,
        "head": neck.inv() * angles_rotation(head),
        "l_arm": _about("Z", -60 + 10 * np.sin(1.3 * t)),
        "r_arm": _about("Z", 60 + 10 * np.sin(1.1 * t)),
        "l_forearm": _about("Y", 20 * np.sin(0.8 * t)),
        "r_forearm": _about("Y", -20 * np.sin(0.7 * t)),
    }
    role_of = {v: k for k, v in names.items()}
    return {j.name: by_role.get(role_of[j.name], rest) for j in joints}


def write_body_bvh(
    path: Path,
    joints: Sequence[Joint],
    rotations: dict[str, Rotation],
    positions: np.ndarray,
    fps: float,
    *,
    order: str = "ZXY",
    indent: str = "\t",
    nan_frames: slice | None = None,
    nan_joint: str | None = None,
    keep_frames: int | None = None,
    decimals: int = 4,
) -> Path:
    """Write a BVH: the root with 6 channels (position, then rotation in ``order``), the
    others with 3 rotation channels; leaves get an ``End Site``.

    ``nan_frames`` of ``nan_joint``'s rotation become ``nan`` (dropped markers);
    ``keep_frames`` writes only that many motion rows under the full ``Frames:`` count (a
    truncated file).
    """
    path.parent.mkdir(parents=True, exist_ok=True)
    children: dict[str | None, list[Joint]] = {}
    for j in joints:
        children.setdefault(j.parent, []).append(j)
    rot_channels = " ".join(f"{axis}rotation" for axis in order)
    lines = ["HIERARCHY"]
    dfs: list[Joint] = []

    def emit(joint: Joint, depth: int) -> None:
        pad = indent * depth
        lines.append(f"{pad}{'ROOT' if joint.parent is None else 'JOINT'} {joint.name}")
        lines.append(f"{pad}{{")
        lines.append(f"{pad}{indent}OFFSET {' '.join(f'{v:.6f}' for v in joint.offset)}")
        if joint.parent is None:
            lines.append(f"{pad}{indent}CHANNELS 6 Xposition Yposition Zposition {rot_channels}")
        else:
            lines.append(f"{pad}{indent}CHANNELS 3 {rot_channels}")
        dfs.append(joint)
        kids = children.get(joint.name, [])
        for kid in kids:
            emit(kid, depth + 1)
        if not kids:
            lines.extend(
                [
                    f"{pad}{indent}End Site",
                    f"{pad}{indent}{{",
                    f"{pad}{indent * 2}OFFSET 0.000000 3.000000 0.000000",
                    f"{pad}{indent}}}",
                ]
            )
        lines.append(f"{pad}}}")

    emit(children[None][0], 0)
    num_frames = positions.shape[0]
    columns = [positions]
    for joint in dfs:
        euler = rotations[joint.name].as_euler(order, degrees=True)
        if nan_frames is not None and joint.name == nan_joint:
            euler[nan_frames] = np.nan
        columns.append(euler)
    data = np.concatenate(columns, axis=1)
    rows = data if keep_frames is None else data[:keep_frames]
    lines += ["MOTION", f"Frames: {num_frames}", f"Frame Time: {1.0 / fps:.6f}"]
    with path.open("w") as f:
        f.write("\n".join(lines) + "\n")
        np.savetxt(f, rows, fmt=f"%.{decimals}f")
    return path


def write_take_bvh(path: Path, names: dict[str, str], duration_s: float, fps: float, **kw) -> Path:
    """A full-body BVH of a take: :func:`body_rotations` at ``fps`` for ``duration_s``."""
    mirror = kw.pop("mirror", False)
    joints = skeleton(names)
    t = np.arange(int(round(duration_s * fps))) / fps
    rotations = body_rotations(joints, names, t, mirror=mirror)
    _, _, position = torso_motion(t)
    return write_body_bvh(path, joints, rotations, position, fps, **kw)


# ---- BEAT v0.2.1 -------------------------------------------------------------------------

# Joint names of the BEAT skeleton (PantoMatrix BEAT loaders, table "beat_joints").
BEAT_JOINTS = {
    "hips": "Hips", "spine": "Spine", "spine1": "Spine1", "spine2": "Spine2",
    "spine3": "Spine3", "neck": "Neck", "neck1": "Neck1", "head": "Head",
    "head_end": "HeadEnd", "l_shoulder": "LeftShoulder", "l_arm": "LeftArm",
    "l_forearm": "LeftForeArm", "l_hand": "LeftHand", "r_shoulder": "RightShoulder",
    "r_arm": "RightArm", "r_forearm": "RightForeArm", "r_hand": "RightHand",
    "l_upleg": "LeftUpLeg", "l_leg": "LeftLeg", "l_foot": "LeftFoot", "l_toe": "LeftToeBase",
    "r_upleg": "RightUpLeg", "r_leg": "RightLeg", "r_foot": "RightFoot",
    "r_toe": "RightToeBase",
}  # fmt: skip
BEAT_FPS = 120.0

# (take stem, sentence indices, f0, what happens). Emotions from the README's id ranges:
# 0_3_3 neutral, 0_65_65 happiness, 0_73_73 anger; type 1 = conversation (neutral).
BEAT_TAKES = [
    ("2_scott_0_65_65", [0, 1, 2, 3], 120.0, "kept"),
    ("2_scott_1_1_1", [4, 5, 6, 7], 118.0, "kept"),
    ("2_scott_0_66_66", [8, 9], 121.0, "motion gap too long"),
    ("4_lawrence_0_73_73", [10, 11, 12, 13], 105.0, "kept"),
    ("4_lawrence_1_3_3", [14, 15, 16, 17], 108.0, "kept"),
    ("4_lawrence_0_74_74", [18, 19], 104.0, "missing file (audio)"),
    ("6_carla_0_3_3", [20, 21, 22, 23], 210.0, "kept"),
    ("6_carla_1_2_2", [24, 25, 26, 27], 205.0, "isolated word"),
]


def write_beat(root: Path) -> Fixture:
    """A BEAT v0.2.1 release: ``root/beat_english_v0.2.1/<id>/<id>_<name>_<t>_<a>_<b>.*``.

    Layout from the README of the PantoMatrix repository (``scripts/BEAT_2022/
    readme_beat.md``, "Dataset / Introcution"): 120 fps BVH, 16 kHz wav, TextGrid words, a
    60 fps blendshape json, an emotion csv and a semantic txt per take. Rotation channels
    X Y Z in file order, as the PantoMatrix loaders read them (``euler ... "XYZ"``).
    Three speakers, 25 kept utterances; bad: a 1 s marker gap on the head in the first
    utterance of a take (that utterance only is excluded), a take without audio, an
    isolated "okay" between long silences.
    """
    release = root / "beat_english_v0.2.1"
    kept, excluded = 0, {}
    for stem, sentence_ids, f0, what in BEAT_TAKES:
        speaker_id = stem.split("_")[0]
        folder = release / speaker_id
        sentences = [SENTENCES[i] for i in sentence_ids]
        if what == "isolated word":
            sentences = sentences[:2] + ["okay"] + sentences[2:]
            text = take_text(sentences, pauses=[0.7, 1.6, 1.6, 0.7], rng_seed=len(stem))
            excluded["too short for an utterance"] = 1
        else:
            text = take_text(sentences, rng_seed=len(stem))
        options = {}
        if what == "motion gap too long":
            options = {"nan_frames": slice(int(2.0 * BEAT_FPS), int(3.0 * BEAT_FPS)),
                       "nan_joint": "Head"}  # fmt: skip
        write_take_bvh(
            folder / f"{stem}.bvh", BEAT_JOINTS, text.duration_s, BEAT_FPS, order="XYZ", **options
        )
        if what != "missing file (audio)":
            write_wav(folder / f"{stem}.wav", voiced_take(text, f0, seed=len(stem)))
        write_word_textgrid(folder / f"{stem}.TextGrid", text)
        (folder / f"{stem}.json").write_text('{"names": [], "frames": []}\n')
        # Emotion intervals (name, start, end, duration, score) and semantic labels.
        (folder / f"{stem}.csv").write_text(f"{stem},0.0,{text.duration_s},{text.duration_s},0\n")
        (folder / f"{stem}.txt").write_text(
            f"beat\t0.0\t{text.duration_s}\t{text.duration_s}\t0.1\tnone\n"
        )
        n = len(sentence_ids)
        if what in ("kept", "isolated word"):
            kept += n
        elif what == "motion gap too long":  # at 2-3 s: the first sentence only
            kept, excluded[what] = kept + n - 1, 1
        else:
            excluded[what] = 1
    return Fixture(root, kept, excluded)


# ---- GENEA 2023 --------------------------------------------------------------------------

# Talking With Hands joint names (GENEA 2022/2023 BVH; e.g. the joint selections of the
# GENEA baselines: b_root, b_spine0..3, b_neck0, b_head, b_r_shoulder ...).
GENEA_JOINTS = {
    "hips": "b_root", "spine": "b_spine0", "spine1": "b_spine1", "spine2": "b_spine2",
    "spine3": "b_spine3", "neck": "b_neck0", "head": "b_head", "head_end": "b_head_null",
    "l_shoulder": "b_l_shoulder", "l_arm": "b_l_arm", "l_forearm": "b_l_forearm",
    "l_hand": "b_l_wrist", "r_shoulder": "b_r_shoulder", "r_arm": "b_r_arm",
    "r_forearm": "b_r_forearm", "r_hand": "b_r_wrist", "l_upleg": "b_l_upleg",
    "l_leg": "b_l_leg", "l_foot": "b_l_talocrural", "l_toe": "b_l_ball",
    "r_upleg": "b_r_upleg", "r_leg": "b_r_leg", "r_foot": "b_r_talocrural",
    "r_toe": "b_r_ball",
}  # fmt: skip
GENEA_FPS = 30.0

# (split, sample, main-agent id, interlocutor id, sentences, f0, what)
GENEA_TAKES = [
    ("trn", "000", 12, 17, [0, 1, 2, 3], 115.0, "kept"),
    ("trn", "001", 17, 12, [4, 5, 6, 7], 190.0, "kept"),
    ("trn", "002", 25, 12, [8, 9, 10, 11], 130.0, "kept"),
    ("trn", "003", 12, 25, [12, 13], 114.0, "trn_2023_v0_003_main-agent.bvh"),
    ("trn", "004", 25, 17, [14], 131.0, "no words in the transcript"),
    ("val", "000", 17, 25, [15, 16, 17], 188.0, "kept"),
    ("tst", "000", 25, 12, [18, 19], 132.0, "missing file (motion)"),
]


def _genea_rows(text: TakeText) -> list[tuple[float, float, str]]:
    """TSV lines of a take: mostly a word per line, as in the release, but some lines hold
    two words ("you know"-style annotations) and some words carry punctuation."""
    rows, words, i = [], text.words, 0
    while i < len(words):
        w, s, e = words[i]
        if i % 7 == 3 and i + 1 < len(words) and words[i + 1][1] - e < 0.1:
            rows.append((s, words[i + 1][2], f"{w} {words[i + 1][0]}"))
            i += 2
            continue
        rows.append((s, e, f"{w.capitalize()}," if i % 5 == 0 else w))
        i += 1
    return rows


def write_genea(root: Path) -> Fixture:
    """A GENEA Challenge 2023 release: ``root/genea2023_dataset/{trn,val,tst}/...``.

    Layout from the challenge's dataset README (``genea_challenge_2023/dataset/README.md``,
    "Folder structure"): per split a ``metadata.csv`` and ``main-agent/`` and
    ``interloctr/`` folders with ``bvh/``, ``wav/``, ``tsv/``; files
    ``<split>_2023_v0_<NNN>_<main-agent|interloctr>.<ext>``; BVH 30 fps, Y-up, facing +Z;
    the test split has no main-agent BVH. Three speakers, 15 kept utterances; bad: a
    truncated BVH, an empty transcript, the test take without motion.
    """
    release = root / "genea2023_dataset"
    kept, excluded = 0, {}
    metadata: dict[str, list[str]] = {}
    for split, sample, main_id, other_id, sentence_ids, f0, what in GENEA_TAKES:
        prefix = f"{split}_2023_v0_{sample}"
        metadata.setdefault(split, []).append(
            f"{prefix},{main_id},fingers_incl,{other_id},fingers_excl"
        )
        main = take_text([SENTENCES[i] for i in sentence_ids], rng_seed=int(sample) + 7)
        # The interlocutor speaks in the main agent's pauses (a dyad): one sentence.
        other = TakeText(
            [(w, s + 0.05, e + 0.05) for w, s, e in take_text([SENTENCES[-1]]).words],
            main.duration_s,
            [],
        )
        for role, text, pitch in (("main-agent", main, f0), ("interloctr", other, 150.0)):
            base = release / split / role
            stem = f"{prefix}_{role}"
            is_main = role == "main-agent"
            if not (is_main and split == "tst"):
                options = {}
                if is_main and what.endswith(".bvh"):  # a truncated file
                    options["keep_frames"] = int(main.duration_s * GENEA_FPS) // 2
                write_take_bvh(
                    base / "bvh" / f"{stem}.bvh", GENEA_JOINTS, main.duration_s, GENEA_FPS,
                    order="ZXY", indent="  ", **options,
                )  # fmt: skip
            write_wav(base / "wav" / f"{stem}.wav", voiced_take(text, pitch, seed=int(sample)))
            rows = [] if (is_main and what == "no words in the transcript") else _genea_rows(text)
            write_tsv(base / "tsv" / f"{stem}.tsv", rows)
        if what == "kept":
            kept += len(sentence_ids)
        else:
            count = len(sentence_ids) if what.endswith(".bvh") else 1  # each segment reads it
            excluded[what] = excluded.get(what, 0) + count
    header = "prefix,main-agent_id,main-agent_has_fingers,interloctr_id,interloctr_has_fingers"
    for split, lines in metadata.items():
        (release / split / "metadata.csv").write_text("\n".join([header, *lines]) + "\n")
    return Fixture(root, kept, excluded)


# ---- ZEGGS -------------------------------------------------------------------------------

# Joint names of the ZEGGS skeleton (data/processed_v1/data_definition.json, bone_names).
ZEGGS_JOINTS = dict(BEAT_JOINTS)  # same names: Hips, Spine ... Spine3, Neck, Neck1, Head
ZEGGS_FPS = 60.0

# (clean file stem, sentences, word file, what)
ZEGGS_TAKES = [
    ("001_Neutral_0_x_1_0", [0, 1, 2, 3, 4, 5], "TextGrid", "kept"),
    ("006_Sad_0_x_1_0", [6, 7, 8, 9, 10, 11], "tsv", "kept"),
    ("011_Happy_0_x_1_0", [12, 13, 14, 15, 16, 17], "TextGrid", "kept"),
    ("001_Neutral_0_mirror_x_1_0", [0, 1, 2, 3, 4, 5], None, "mirrored copy"),
    ("016_Relaxed_0_x_1_0", [18, 19], None, "no word alignment"),
]


def write_zeggs(root: Path) -> Fixture:
    """A ZEGGS release's clean folder: ``root/data/clean/<NNN>_<Style>_<k>[_mirror]_x_1_0.*``.

    Layout from the ZeroEGGS repository (``README.md`` "ZEGGS Dataset";
    ``zeggs/data_pipeline.py`` names the trimmed files ``<anim stem>_x_<ratio>``): 60 fps
    BVH (written by ``zeggs/anim/bvh.py``: tab indents, channel order zyx by default) and
    16 kHz wav; the release has no transcripts, so the word files here stand for the
    user's forced alignments. One speaker, three styles, 18 kept utterances; bad: a mirrored
    copy and a take without words.
    """
    clean = root / "data" / "clean"
    kept, excluded = 0, {}
    for stem, sentence_ids, words_kind, what in ZEGGS_TAKES:
        text = take_text([SENTENCES[i] for i in sentence_ids], rng_seed=int(stem[:3]))
        write_take_bvh(
            clean / f"{stem}.bvh", ZEGGS_JOINTS, text.duration_s, ZEGGS_FPS, order="ZYX",
            mirror="mirror" in stem,
        )  # fmt: skip
        write_wav(clean / f"{stem}.wav", voiced_take(text, 200.0 + int(stem[:3]), seed=3))
        if words_kind == "TextGrid":
            write_word_textgrid(clean / f"{stem}.TextGrid", text, phones=False)
        elif words_kind == "tsv":
            write_tsv(clean / f"{stem}.tsv", [(s, e, w) for w, s, e in text.words])
        if what == "kept":
            kept += len(sentence_ids)
        else:
            excluded[what] = excluded.get(what, 0) + 1
    return Fixture(root, kept, excluded)


# ---- BEAT2 -------------------------------------------------------------------------------

BEAT2_FPS = 30.0
SMPLX_NECK, SMPLX_HEAD, SMPLX_SPINE1, SMPLX_PELVIS = 12, 15, 3, 0

# (take id, split type, sentences, f0, what)
BEAT2_TAKES = [
    ("1_wayne_0_1_1", "train", [0, 1, 2, 3], 112.0, "kept"),
    ("1_wayne_0_103_103", "test", [4, 5, 6, 7], 113.0, "kept"),
    ("3_solomon_0_81_81", "train", [8, 9, 10, 11], 98.0, "kept"),
    ("3_solomon_1_2_2", "additional", [12, 13, 14, 15], 99.0, "kept"),
    ("5_stewart_1_1_1", "val", [16, 17, 18, 19], 125.0, "kept"),
    ("5_stewart_0_96_96", "train", [20, 21], 126.0, "missing file (transcript)"),
    ("1_wayne_0_9_9", "train", [22, 23], 111.0, "1_wayne_0_9_9.npz"),
]


def smplx_poses(t: np.ndarray) -> np.ndarray:
    """(T, 55, 3) SMPL-X local axis-angle: pelvis turns, spine1 bends, and the neck and head
    share the known head rotation relative to spine3 (``R_neck R_head = head_in_torso``)."""
    poses = np.zeros((t.size, 55, 3))
    hips, spine, _ = torso_motion(t)
    poses[:, SMPLX_PELVIS] = hips.as_rotvec()
    poses[:, SMPLX_SPINE1] = spine.as_rotvec()
    target = angles_rotation(head_in_torso(t))
    neck = _about("X", 3 * np.sin(0.6 * t))
    poses[:, SMPLX_NECK] = neck.as_rotvec()
    poses[:, SMPLX_HEAD] = (neck.inv() * target).as_rotvec()
    poses[:, 16] = _about("Z", -60 + 5 * np.sin(t)).as_rotvec()
    poses[:, 17] = _about("Z", 60 + 5 * np.sin(t)).as_rotvec()
    return poses


def write_beat2_npz(path: Path, poses: np.ndarray, fps: float = BEAT2_FPS) -> Path:
    """A BEAT2 ``smplxflame_30`` file with the keys of PantoMatrix ``emage_utils/
    motion_io.py`` (``beat_format_save``): betas (300,), poses (N, 165), expressions
    (N, 100), trans (N, 3), model, gender, mocap_frame_rate."""
    path.parent.mkdir(parents=True, exist_ok=True)
    n = poses.shape[0]
    extra = {
        "betas": np.zeros(300),
        "expressions": np.zeros((n, 100)),
        "trans": np.zeros((n, 3)),
        "model": np.array("smplx2020"),
        "gender": np.array("neutral"),
    }
    try:  # the one implementation of the format, once it exists
        from hmjax.data.formats.smplx import write_smplx_npz
    except ImportError:
        with path.open("wb") as f:
            np.savez(f, poses=poses.reshape(n, 165), mocap_frame_rate=np.array(int(fps)), **extra)
        return path
    write_smplx_npz(path, poses, fps, **extra)
    return path


def write_beat2(root: Path) -> Fixture:
    """A BEAT2 release: ``root/BEAT2/beat_english_v2.0.0/{smplxflame_30,wave16k,textgrid}``
    and ``train_test_split.csv``.

    Layout from the PantoMatrix EMAGE config (``data_path: ./BEAT2/beat_english_v2.0.0/``,
    ``pose_rep: smplxflame_30``, ``word_rep: textgrid``) and its BEAT2 loader (audio in
    ``wave16k``, split file columns ``id,type``). Three speakers, 20 kept utterances; bad: a
    take without its TextGrid, a take whose npz is not a zip archive.
    """
    release = root / "BEAT2" / "beat_english_v2.0.0"
    kept, excluded = 0, {}
    split_rows = ["id,type"]
    for stem, split, sentence_ids, f0, what in BEAT2_TAKES:
        split_rows.append(f"{stem},{split}")
        text = take_text([SENTENCES[i] for i in sentence_ids], rng_seed=len(stem))
        t = np.arange(int(round(text.duration_s * BEAT2_FPS))) / BEAT2_FPS
        npz = release / "smplxflame_30" / f"{stem}.npz"
        if what.endswith(".npz"):  # not a zip archive: unreadable
            npz.parent.mkdir(parents=True, exist_ok=True)
            npz.write_bytes(b"PK\x03\x04 truncated download")
        else:
            write_beat2_npz(npz, smplx_poses(t))
        write_wav(release / "wave16k" / f"{stem}.wav", voiced_take(text, f0, seed=len(stem)))
        if what != "missing file (transcript)":
            write_word_textgrid(release / "textgrid" / f"{stem}.TextGrid", text)
        if what == "kept":
            kept += len(sentence_ids)
        else:
            count = len(sentence_ids) if what.endswith(".npz") else 1
            excluded[what] = excluded.get(what, 0) + count
    (release / "train_test_split.csv").write_text("\n".join(split_rows) + "\n")
    return Fixture(root, kept, excluded)
