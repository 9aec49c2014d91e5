"""See and hear head motion: BVH files, head videos with the speech, side by side.

::

    from hmjax.render import render_video, write_bvh, read_bvh

    write_bvh("take.bvh", angles)                      # (T, 3) degrees, 120 fps
    motion = read_bvh("take.bvh")                      # HeadMotion(angles, fps, ...)
    render_video("take.mp4", angles, audio_path="take.wav")              # one head
    render_video("cmp.mp4", [a1, a2, a3], audio_path="take.wav",
                 labels=["C1", "C2", "C3-1"])                             # side by side
    render_clips("clips/", {"C1": a1, "C3-1": a3}, audio_path="take.wav")  # one file each

The BVH names are those of :mod:`hmjax.data.formats.bvh`; the renderer's names are imported on
first use (``import hmjax.render`` does not pay for Pillow and ffmpeg).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from hmjax._util.lazy import lazy_exports
from hmjax.data.formats.bvh import read_bvh
from hmjax.data.formats.bvh_file import BVH_CHANNEL_ORDERS, write_bvh

_EXPORTS = {
    "HeadMesh": "hmjax.render.head",
    "head_mesh": "hmjax.render.head",
    "RenderError": "hmjax.render.video",
    "ffmpeg_exe": "hmjax.render.video",
    "render_clips": "hmjax.render.video",
    "render_frames": "hmjax.render.video",
    "render_video": "hmjax.render.video",
}

__all__ = [
    "BVH_CHANNEL_ORDERS",
    "HeadMesh",
    "RenderError",
    "ffmpeg_exe",
    "head_mesh",
    "read_bvh",
    "render_clips",
    "render_frames",
    "render_video",
    "write_bvh",
]


__getattr__, __dir__ = lazy_exports("hmjax.render", _EXPORTS, globals(), submodules=True)

if TYPE_CHECKING:  # for type checkers and IDEs
    from hmjax.render.head import HeadMesh, head_mesh
    from hmjax.render.video import (
        RenderError,
        ffmpeg_exe,
        render_clips,
        render_frames,
        render_video,
    )
