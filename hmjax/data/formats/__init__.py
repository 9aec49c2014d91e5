"""Host-side file formats, below every package that reads or writes them.

::

    from hmjax.data.formats import read_bvh, write_bvh              # BVH (Root -> Neck -> Head)
    read_bvh(path, reference="auto", up="auto", forward="auto")   # head in the torso's frame
    from hmjax.data.formats import read_smplx_head, write_smplx_npz # SMPL-X .npz (BEAT2)
    from hmjax.data.formats import read_headpose_csv, write_headpose_csv   # NAME.headpose.csv
    from hmjax.data.formats import read_word_tier, write_word_tier  # NAME.TextGrid, tier "words"
    from hmjax.data.formats import read_speakers, write_speakers    # speakers.csv
    from hmjax.data.formats import HeadMotion, fill_gaps, safe_name

Head angles are (T, 3) degrees, (pitch, yaw, roll), on the 120 fps grid
(:mod:`hmjax.data.formats.motion`); the rotation convention is that of
:mod:`hmjax.data.formats.bvh`.
Bad files raise :class:`hmjax._util.errors.BadInputError` naming the file and the problem.

Names are imported on first use: a module that needs only :func:`safe_name` (a TTS worker
process) does not pay for pandas, SciPy and praatio.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from hmjax._util.lazy import lazy_exports

_EXPORTS = {
    "BVH_CHANNEL_ORDERS": "hmjax.data.formats.bvh_file",
    "angles_to_euler": "hmjax.data.formats.bvh_file",
    "euler_to_angles": "hmjax.data.formats.bvh_file",
    "bvh_skeleton": "hmjax.data.formats.bvh_file",
    "find_head_joint": "hmjax.data.formats.bvh",
    "read_bvh": "hmjax.data.formats.bvh",
    "write_bvh": "hmjax.data.formats.bvh_file",
    "HEADPOSE_COLUMNS": "hmjax.data.formats.headpose_csv",
    "read_headpose_csv": "hmjax.data.formats.headpose_csv",
    "write_headpose_csv": "hmjax.data.formats.headpose_csv",
    "DEFAULT_MAX_GAP_S": "hmjax.data.formats.motion",
    "HEAD_ANGLES": "hmjax.data.formats.motion",
    "HEAD_FPS": "hmjax.data.formats.motion",
    "HeadMotion": "hmjax.data.formats.motion",
    "check_angles": "hmjax.data.formats.motion",
    "fill_gaps": "hmjax.data.formats.motion",
    "resample_angles": "hmjax.data.formats.motion",
    "safe_name": "hmjax.data.formats.names",
    "read_smplx_head": "hmjax.data.formats.smplx",
    "write_smplx_npz": "hmjax.data.formats.smplx",
    "SPEAKER_COLUMNS": "hmjax.data.formats.speakers_csv",
    "read_speakers": "hmjax.data.formats.speakers_csv",
    "write_speakers": "hmjax.data.formats.speakers_csv",
    "read_word_tier": "hmjax.data.formats.textgrid",
    "write_word_tier": "hmjax.data.formats.textgrid",
}

__all__ = [
    "BVH_CHANNEL_ORDERS",
    "DEFAULT_MAX_GAP_S",
    "HEADPOSE_COLUMNS",
    "HEAD_ANGLES",
    "HEAD_FPS",
    "HeadMotion",
    "SPEAKER_COLUMNS",
    "angles_to_euler",
    "bvh_skeleton",
    "check_angles",
    "euler_to_angles",
    "fill_gaps",
    "find_head_joint",
    "read_bvh",
    "read_headpose_csv",
    "read_smplx_head",
    "read_speakers",
    "read_word_tier",
    "resample_angles",
    "safe_name",
    "write_bvh",
    "write_headpose_csv",
    "write_smplx_npz",
    "write_speakers",
    "write_word_tier",
]


__getattr__, __dir__ = lazy_exports("hmjax.data.formats", _EXPORTS, globals(), submodules=True)


if TYPE_CHECKING:  # for type checkers and IDEs
    from hmjax.data.formats.bvh import find_head_joint, read_bvh
    from hmjax.data.formats.bvh_file import (
        BVH_CHANNEL_ORDERS,
        angles_to_euler,
        bvh_skeleton,
        euler_to_angles,
        write_bvh,
    )
    from hmjax.data.formats.headpose_csv import (
        HEADPOSE_COLUMNS,
        read_headpose_csv,
        write_headpose_csv,
    )
    from hmjax.data.formats.motion import (
        DEFAULT_MAX_GAP_S,
        HEAD_ANGLES,
        HEAD_FPS,
        HeadMotion,
        check_angles,
        fill_gaps,
        resample_angles,
    )
    from hmjax.data.formats.names import safe_name
    from hmjax.data.formats.smplx import read_smplx_head, write_smplx_npz
    from hmjax.data.formats.speakers_csv import SPEAKER_COLUMNS, read_speakers, write_speakers
    from hmjax.data.formats.textgrid import read_word_tier, write_word_tier
