"""The study folder: ``manifest.json``, the served ``site/`` and opaque video names.

::

    DIR/manifest.json            segments, conditions and which video is which (NOT served)
    DIR/audio/SEGMENT.wav        the concatenated TTS audio of each segment (NOT served)
    DIR/motion/SEGMENT.npz       the head angles of each condition, 120 fps (NOT served)
    DIR/site/index.html          the rating page (hmjax/study/static), served as it is
    DIR/site/study.js, study.css
    DIR/site/videos/ID.mp4       one video per (segment, condition); ID is random hex

Raters only ever see ``site/`` and the JSON API, so nothing they can read names a
condition: video file names are random, and the condition of each is recorded only in
``manifest.json``, outside the served folder.
"""

from __future__ import annotations

import json
import re
import secrets
import shutil
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

from hmjax._util.files import atomic_file

__all__ = [
    "MANIFEST",
    "QUESTION",
    "SCALE",
    "Segment",
    "Study",
    "StudyError",
    "Video",
    "load_study",
    "new_video_id",
    "write_study",
]

MANIFEST = "manifest.json"
SITE = "site"
FORMAT = "hmjax.study/1"
STATIC_FILES = ("index.html", "study.js", "study.css")
#: The question of Sec. 5.3: the naturalness of the head motion, on a 5-point Likert scale.
QUESTION = "How natural is the head motion of the character in this video?"
SCALE = (
    (1, "very unnatural"),
    (2, "unnatural"),
    (3, "neither natural nor unnatural"),
    (4, "natural"),
    (5, "very natural"),
)
_ID = re.compile(r"^[0-9a-f]{16}$")
_SEGMENT = re.compile(r"^[A-Za-z0-9_-]{1,64}$")


class StudyError(ValueError):
    """A study folder or stimulus set that cannot be written or served."""


@dataclass(frozen=True)
class Video:
    """One stimulus: an opaque ``id``, its ``condition`` (server-side only), ``file``
    relative to ``site/``."""

    id: str
    condition: str
    file: str


@dataclass(frozen=True)
class Segment:
    """One segment (two consecutive turns) and its videos, one per condition."""

    id: str
    videos: tuple[Video, ...]
    info: dict = field(default_factory=dict)

    def video(self, video_id: str) -> Video | None:
        return next((v for v in self.videos if v.id == video_id), None)


@dataclass
class Study:
    """A study folder as :func:`load_study` reads it."""

    root: Path
    segments: list[Segment]
    conditions: list[str]
    question: str = QUESTION
    scale: tuple[tuple[int, str], ...] = SCALE
    meta: dict = field(default_factory=dict)

    @property
    def site(self) -> Path:
        return self.root / SITE

    def segment(self, segment_id: str) -> Segment | None:
        return next((s for s in self.segments if s.id == segment_id), None)

    @property
    def corpus(self) -> str:
        return str(self.meta.get("corpus", ""))


def new_video_id() -> str:
    """A random 16-hex-digit video id (unguessable, says nothing about the condition)."""
    return secrets.token_hex(8)


def _write_json(path: Path, data) -> None:
    with atomic_file(path, "w") as f:
        json.dump(data, f, indent=1)
        f.write("\n")


def copy_page(site: Path) -> None:
    """Copy the static rating page (package data ``hmjax/study/static``) into ``site``."""
    site.mkdir(parents=True, exist_ok=True)
    static = resources.files("hmjax.study") / "static"
    for name in STATIC_FILES:
        (site / name).write_bytes((static / name).read_bytes())


def write_study(
    root: str | Path,
    stimuli: Mapping[str, Mapping[str, str | Path]],
    *,
    segment_info: Mapping[str, dict] | None = None,
    meta: dict | None = None,
    overwrite: bool = False,
    move: bool = False,
) -> Study:
    """Lay out a study folder from finished videos.

    Args:
        root: the study folder (created).
        stimuli: ``{segment id: {condition: mp4 path}}``; every segment needs the same
            conditions. Videos are copied (or moved, ``move=True``) to
            ``site/videos/<random id>.mp4``.
        segment_info: per segment, JSON-serialisable details for the manifest (utterances,
            speaker, voice, duration, audio file).
        meta: study-wide details for the manifest (corpus label, settings, timings).
        overwrite: replace ``site/`` and ``manifest.json`` of a study already in ``root``.

    Raises:
        StudyError: no segments, segments with different conditions, fewer than two
            conditions, a bad segment id, a missing video, or an existing study without
            ``overwrite``.
    """
    root = Path(root)
    if not stimuli:
        raise StudyError("a study needs at least one segment")
    conditions = list(next(iter(stimuli.values())))
    if len(conditions) < 2:
        raise StudyError(f"a study compares at least two conditions, got {conditions}")
    for seg, videos in stimuli.items():
        if not _SEGMENT.match(seg):
            raise StudyError(f"segment id {seg!r}: use 1-64 letters, digits, '_' or '-'")
        if list(videos) != conditions:
            raise StudyError(f"segment {seg} has conditions {list(videos)}, not {conditions}")
        for condition, path in videos.items():
            if not Path(path).is_file():
                raise StudyError(f"segment {seg}, condition {condition}: no video {path}")
    if (root / MANIFEST).exists() and not overwrite:
        raise StudyError(f"{root}: already holds a study ({MANIFEST}); pass overwrite")
    root.mkdir(parents=True, exist_ok=True)
    site = root / SITE
    if site.exists():
        shutil.rmtree(site)
    copy_page(site)
    (site / "videos").mkdir()
    segments = []
    info = dict(segment_info or {})
    for seg, videos in stimuli.items():
        items = []
        for condition, path in videos.items():
            vid = new_video_id()
            target = site / "videos" / f"{vid}.mp4"
            (shutil.move if move else shutil.copyfile)(str(path), str(target))
            items.append(Video(vid, condition, f"videos/{vid}.mp4"))
        segments.append(Segment(seg, tuple(items), dict(info.get(seg, {}))))
    study = Study(root, segments, conditions, meta=dict(meta or {}))
    _write_json(root / MANIFEST, _manifest(study))
    return study


def _manifest(study: Study) -> dict:
    return {
        "format": FORMAT,
        "note": "server-side only: maps the opaque video ids to conditions; never serve it",
        "question": study.question,
        "scale": [list(s) for s in study.scale],
        "conditions": study.conditions,
        "segments": [
            {
                "id": s.id,
                **s.info,
                "videos": [
                    {"id": v.id, "condition": v.condition, "file": v.file} for v in s.videos
                ],
            }
            for s in study.segments
        ],
        **study.meta,
    }


def load_study(root: str | Path) -> Study:
    """Read and check a study folder (manifest, page and every video present).

    Raises:
        StudyError: no manifest, another format, duplicate or malformed ids, a segment
            without every condition, or a missing file; the message names the folder.
    """
    root = Path(root)
    path = root / MANIFEST
    if not path.is_file():
        raise StudyError(f"{root}: no {MANIFEST}; build the study with `hmjax study build`")
    try:
        data = json.loads(path.read_text())
    except ValueError as err:
        raise StudyError(f"{path}: not JSON ({err})") from None
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise StudyError(f"{path}: not an hmjax study manifest (format {FORMAT!r})")
    conditions = list(data.get("conditions", []))
    segments, seen = [], set()
    for item in data.get("segments", []):
        seg = item.get("id")
        if not isinstance(seg, str) or not _SEGMENT.match(seg) or seg in seen:
            raise StudyError(f"{path}: bad or duplicate segment id {seg!r}")
        seen.add(seg)
        videos = []
        for v in item.get("videos", []):
            if not _ID.match(str(v.get("id"))) or v["id"] in seen:
                raise StudyError(
                    f"{path}: segment {seg}: bad or duplicate video id {v.get('id')!r}"
                )
            seen.add(v["id"])
            if v.get("file") != f"videos/{v['id']}.mp4":
                raise StudyError(f"{path}: segment {seg}: video file must be videos/<id>.mp4")
            if not (root / SITE / v["file"]).is_file():
                raise StudyError(f"{path}: segment {seg}: missing {root / SITE / v['file']}")
            videos.append(Video(v["id"], str(v.get("condition")), v["file"]))
        if sorted(v.condition for v in videos) != sorted(conditions):
            raise StudyError(f"{path}: segment {seg} does not have one video per condition")
        info = {k: val for k, val in item.items() if k not in ("id", "videos")}
        segments.append(Segment(seg, tuple(videos), info))
    if not segments:
        raise StudyError(f"{path}: the study has no segments")
    for name in STATIC_FILES:
        if not (root / SITE / name).is_file():
            raise StudyError(f"{root}: the page file {SITE}/{name} is missing")
    known = {"format", "note", "question", "scale", "conditions", "segments"}
    scale = tuple((int(a), str(b)) for a, b in data.get("scale", SCALE))
    meta = {k: v for k, v in data.items() if k not in known}
    return Study(root, segments, conditions, str(data.get("question", QUESTION)), scale, meta)


def check_conditions(conditions: Sequence[str], allowed: Sequence[str]) -> list[str]:
    """``conditions`` as a list, refusing unknown, repeated or fewer than two."""
    conditions = [c.strip() for c in conditions if c.strip()]
    bad = [c for c in conditions if c not in allowed]
    if bad:
        raise StudyError(f"unknown condition(s) {bad}; choose from {list(allowed)}")
    if len(set(conditions)) != len(conditions):
        raise StudyError(f"repeated condition in {conditions}")
    if len(conditions) < 2:
        raise StudyError(f"a study compares at least two conditions, got {conditions}")
    return conditions
