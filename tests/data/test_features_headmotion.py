"""Head-motion readers: IEMOCAP MOCAP_head, CSV at any rate, BVH in any channel order."""

from __future__ import annotations

import itertools
import re

import numpy as np
import pytest
from helpers.corpus_fixtures import head_curves, write_bvh, write_headpose_csv, write_mocap_head
from helpers.reference import elementary_rotation, pitch_yaw_roll

from hmjax.data.features import (
    BadInputError,
    fill_gaps,
    read_bvh,
    read_headpose_csv,
    read_iemocap_head,
)


def test_iemocap_columns_reordered_topitch_yaw_roll(tmp_path):
    angles = head_curves(240)
    path = write_mocap_head(tmp_path / "u.txt", angles)
    head = read_iemocap_head(path)
    assert head.fps == 120.0 and head.filled_frames == 0
    np.testing.assert_allclose(head.angles, angles, atol=1e-6)
    # The file itself is pitch, roll, yaw: column 3 of a row is roll.
    row = path.read_text().splitlines()[2].split()
    assert float(row[3]) == pytest.approx(angles[0, 2], abs=1e-6)


def test_iemocap_short_gaps_interpolated_linearly(tmp_path):
    # A ramp is reproduced exactly by linear interpolation: the oracle for the fill.
    t = np.arange(360) / 120.0
    ramp = np.stack([3 * t, -2 * t + 1, 0.5 * t], axis=1)
    holey = ramp.copy()
    holey[100:115] = np.nan  # dropped markers: NaN rows ...
    path = write_mocap_head(tmp_path / "u.txt", holey, drop=range(115, 130))  # ... and no rows
    head = read_iemocap_head(path)
    assert head.angles.shape == (360, 3)
    assert head.filled_frames == 30  # 0.25 s: the limit is inclusive
    np.testing.assert_allclose(head.angles, ramp, atol=1e-6)


def test_iemocap_long_gap_and_all_nan_are_reported(tmp_path):
    angles = head_curves(240)
    angles[50:86] = np.nan  # 0.3 s
    path = write_mocap_head(tmp_path / "gap.txt", angles)
    with pytest.raises(BadInputError, match=r"motion gap too long: 0\.300 s .* at 0\.417 s") as err:
        read_iemocap_head(path)
    assert err.value.path == path and "gap.txt" in str(err.value)
    # A looser limit accepts the same file.
    assert read_iemocap_head(path, max_gap_s=0.5).filled_frames == 36
    nan_path = write_mocap_head(tmp_path / "nan.txt", np.full((50, 3), np.nan))
    with pytest.raises(BadInputError, match="all NaN"):
        read_iemocap_head(nan_path)
    with pytest.raises(BadInputError, match="missing file"):
        read_iemocap_head(tmp_path / "absent.txt")
    (tmp_path / "empty.txt").write_text("Frame# Time pitch roll yaw tra_x tra_y tra_z\n\n")
    with pytest.raises(BadInputError, match="no motion rows"):
        read_iemocap_head(tmp_path / "empty.txt")


def test_fill_gaps_holds_edges():
    x = np.arange(10, dtype=float)[:, None].repeat(3, axis=1)
    x[:2] = np.nan
    x[-1] = np.nan
    filled, missing = fill_gaps(x, fps=120.0)
    np.testing.assert_array_equal(filled[:3, 0], [2, 2, 2])
    assert filled[-1, 0] == 8 and missing.sum() == 3


def test_csv_25fps_resampled_to_120fps_grid(tmp_path):
    n, fps = 100, 25.0
    src_t = np.arange(n) / fps
    src = np.stack([np.sin(src_t), np.cos(2 * src_t), src_t], axis=1) * 10
    face = np.ones(n, dtype=int)
    face[40:45] = 0  # 0.2 s without a face: a gap
    path = write_headpose_csv(tmp_path / "a.headpose.csv", src, fps=fps, face=face)
    head = read_headpose_csv(path)
    assert head.source_fps == pytest.approx(25.0)
    assert head.angles.shape == (round(n * 120 / 25), 3)  # 4.0 s of motion, 480 frames
    # Where grid and source frames coincide (every 24 output frames), the values match.
    for k in range(0, 40):
        if k % 5 == 0:
            np.testing.assert_allclose(head.angles[k * 24 // 5], src[k], atol=1e-5)
    # Elsewhere: linear interpolation of the source (gap filled linearly too).
    ok = face.astype(bool)
    grid = np.arange(head.angles.shape[0]) / 120.0
    expected = np.stack([np.interp(grid, src_t[ok], src[ok, i]) for i in range(3)], axis=1)
    np.testing.assert_allclose(head.angles, expected, atol=1e-5)


def test_csv_errors(tmp_path):
    src = head_curves(50)
    face = np.ones(50, dtype=int)
    face[10:20] = 0  # 0.4 s at 25 fps
    path = write_headpose_csv(tmp_path / "g.headpose.csv", src, face=face)
    with pytest.raises(BadInputError, match="motion gap too long"):
        read_headpose_csv(path)
    with pytest.raises(BadInputError, match="missing column"):
        read_headpose_csv(path, angle_columns=("p", "y", "r"))
    path = write_headpose_csv(tmp_path / "n.headpose.csv", src, face=np.zeros(50, dtype=int))
    with pytest.raises(BadInputError, match="all NaN"):
        read_headpose_csv(path)


@pytest.mark.parametrize("order", ["".join(p) for p in itertools.permutations("XYZ")])
def test_bvh_any_channel_order(tmp_path, order):
    rng = np.random.default_rng(0)
    n = 24
    euler = np.round(rng.uniform(-30, 30, size=(n, 3)), 6)  # channel order, as written
    channels = [f"{axis}rotation" for axis in order]
    root = np.zeros((n, 6))
    data = np.concatenate([root, euler], axis=1)
    path = write_bvh(tmp_path / "a.bvh", {"Head": channels}, data, frame_time=1 / 120)
    head = read_bvh(path, joint="Head")
    r = np.eye(3)
    for k in range(3):
        r = r @ elementary_rotation(order[k], euler[:, k])
    np.testing.assert_allclose(head.angles, pitch_yaw_roll(r), atol=1e-6)


@pytest.mark.parametrize("option", [{"max_gap_s": -1.0}, {"fps": 0}, {"fps": "fast"}])
def test_bvh_bad_option_is_the_callers_error_not_a_bad_file(tmp_path, option):
    """A corpus build excludes bad files and goes on: a bad option must not look like one
    (it would exclude every utterance instead of failing once)."""
    data = np.concatenate([np.zeros((24, 6)), np.ones((24, 3))], axis=1)
    channels = ["Zrotation", "Xrotation", "Yrotation"]
    path = write_bvh(tmp_path / "a.bvh", {"Head": channels}, data, frame_time=1 / 120)
    with pytest.raises(ValueError, match=next(iter(option))) as info:
        read_bvh(path, **option)
    assert not isinstance(info.value, BadInputError)
    assert read_bvh(path).angles.shape == (24, 3)  # the file itself is fine


def test_bvh_single_axis_chain_and_resampling(tmp_path):
    n = 30
    t = np.arange(n) / 30.0
    neck = np.stack([np.zeros(n), 2 * t, np.zeros(n)], axis=1)  # Zrot Xrot Yrot: pitch 2t
    head = np.stack([np.zeros(n), 3 * t, np.zeros(n)], axis=1)  # Zrot Xrot Yrot: pitch 3t
    data = np.concatenate([np.zeros((n, 6)), neck, head], axis=1)
    channels = ["Zrotation", "Xrotation", "Yrotation"]
    path = write_bvh(tmp_path / "c.bvh", {"Neck": channels, "Head": channels}, data, 1 / 30)
    only_head = read_bvh(path, joint="Head")
    both = read_bvh(path, joint=("Neck", "Head"))
    assert only_head.source_fps == pytest.approx(30.0)
    assert only_head.angles.shape == (120, 3)  # 1 s at 30 fps -> 120 frames at 120 fps
    grid = np.arange(120) / 120.0
    np.testing.assert_allclose(only_head.angles[:, 0], np.interp(grid, t, 3 * t), atol=1e-5)
    np.testing.assert_allclose(both.angles[:, 0], np.interp(grid, t, 5 * t), atol=1e-5)
    np.testing.assert_allclose(both.angles[:, 1:], 0.0, atol=1e-9)


def test_bvh_without_the_joint_or_malformed(tmp_path):
    data = np.zeros((5, 9))
    path = write_bvh(
        tmp_path / "b.bvh", {"Neck": ["Xrotation", "Yrotation", "Zrotation"]}, data, 1 / 120
    )
    with pytest.raises(BadInputError, match="no joint named 'Head'") as err:
        read_bvh(path)
    assert "b.bvh" in str(err.value)
    (tmp_path / "x.bvh").write_text("not a bvh")
    with pytest.raises(BadInputError, match="not a BVH"):
        read_bvh(tmp_path / "x.bvh")


# ---- bad input -------------------------------------------------------------------------
# Each bad file gives a BadInputError naming the file and the problem (row, column and value
# where there is one), or a documented finite result; never a bare ValueError, a silent
# wrap of a corrupt value, or a huge allocation.

_CSV_HEADER = "frame,time_s,face_found,pitch_deg,yaw_deg,roll_deg"


def _csv_rows(n=50, fps=25.0):
    return [
        f"{i},{i / fps:.4f},1,{np.sin(i / 5):.4f},{2 * np.cos(i / 7):.4f},1.0" for i in range(n)
    ]


def _with_cell(rows, row, column, value):
    cells = rows[row].split(",")
    cells[_CSV_HEADER.split(",").index(column)] = value
    return rows[:row] + [",".join(cells)] + rows[row + 1 :]


@pytest.mark.parametrize(
    "rows, message",
    [
        (
            _with_cell(_csv_rows(), 4, "pitch_deg", "abc"),
            "non-numeric value 'abc' in column 'pitch_deg', row 5",
        ),
        (
            _with_cell(_csv_rows(), 9, "time_s", "xx"),
            "non-numeric value 'xx' in column 'time_s', row 10",
        ),
        (
            _with_cell(_csv_rows(), 2, "face_found", "yes"),
            "non-numeric value 'yes' in column 'face_found', row 3",
        ),
        (
            _with_cell(_csv_rows(), 4, "pitch_deg", "1e300"),
            "implausible head angle 1e+300 deg in column 'pitch_deg', row 5 (limit +-360 deg)",
        ),
        (
            [r.rsplit(",", 1)[0] + ",1e30" for r in _csv_rows()],
            "implausible head angle 1e+30 deg in column 'roll_deg', row 1",
        ),
        (
            _with_cell(_csv_rows(), 0, "yaw_deg", "400"),
            "implausible head angle 400 deg in column 'yaw_deg', row 1",
        ),
        (
            _with_cell(_csv_rows(), 7, "yaw_deg", "-inf"),
            "implausible head angle -inf deg in column 'yaw_deg', row 8",
        ),
        (
            _with_cell(_with_cell(_csv_rows(), 20, "pitch_deg", "170"), 21, "pitch_deg", "171"),
            "implausible head rotation: pitch 171.0 deg at 0.840 s is 170.6 deg from the median",
        ),
        (_csv_rows()[:-1] + ["49,1e30,1,1,2,3"], "motion gap too long: 1e+30 s without rows"),
        (
            _csv_rows(20) + [f"{i},{i / 25 + 0.5:.4f},1,1,2,3" for i in range(20, 40)],
            "motion gap too long: 0.5 s without rows after row 20 (0.760 s)",
        ),
        (
            _with_cell(_csv_rows(), 3, "time_s", "0.08"),
            "column 'time_s' is not strictly increasing",
        ),
        (
            [f"{i},{i + 0.3:.4f},1,1,2,3" for i in range(3)],
            "motion gap too long: rows every 1 s",
        ),
        (
            [f"{i},{i * 0.04 + 0.3:.4f},1,1,2,3" for i in range(50)],
            "motion gap too long: 0.3 s without rows before the first row",
        ),
        (
            [f"{i},{i * 1e-9},1,1,2,3" for i in range(5)],
            "motion ends at 4e-09 s, before one 120 fps frame",
        ),
        (_csv_rows()[:1], "need at least 2 rows, found 1"),
        ([], "need at least 2 rows, found 0"),
        (_csv_rows()[:3] + ["3,0.12,1,1,2,3,9,9"] + _csv_rows()[4:], "unreadable CSV"),
    ],
    ids=lambda v: v if isinstance(v, str) else None,
)
def test_bad_headpose_csv(tmp_path, rows, message):
    path = tmp_path / "u.headpose.csv"
    path.write_text("\n".join([_CSV_HEADER] + rows) + "\n")
    with pytest.raises(BadInputError, match=re.escape(message)) as err:
        read_headpose_csv(path)
    assert err.value.path == path and str(err.value).startswith(f"{path}: ")


@pytest.mark.parametrize(
    "content, message",
    [
        (b"", "empty CSV"),
        (bytes(range(256)) * 8, "unreadable CSV"),
        (b"\x00" * 100, "missing column(s)"),
        (_CSV_HEADER.encode().replace(b"frame", b"fr\xe9me") + b"\n0,0,1,1,2,3\n", "unreadable"),
    ],
)
def test_unreadable_headpose_csv(tmp_path, content, message):
    path = tmp_path / "u.headpose.csv"
    path.write_bytes(content)
    with pytest.raises(BadInputError, match=re.escape(message)) as err:
        read_headpose_csv(path)
    assert err.value.path == path
    with pytest.raises(BadInputError, match="missing file"):
        read_headpose_csv(tmp_path)  # a directory


def test_headpose_csv_documented_finite_results(tmp_path):
    path = tmp_path / "u.headpose.csv"
    # A last row cut mid-way: its missing cells are a gap, held at the last full row.
    text = "\n".join([_CSV_HEADER] + _csv_rows()) + "\n"
    path.write_text(text[: text.rindex(",")] + "\n")
    head = read_headpose_csv(path)
    assert head.angles.shape == (240, 3) and np.isfinite(head.angles).all()
    # Empty cells are missing frames; a short run is filled.
    path.write_text("\n".join([_CSV_HEADER] + _with_cell(_csv_rows(), 5, "yaw_deg", "")) + "\n")
    assert np.isfinite(read_headpose_csv(path).angles).all()
    # Rows not written, within the gap limit: the output still spans the last row's time.
    rows = _csv_rows(20) + [f"{i},{i / 25 + 0.12:.4f},1,1,2,3" for i in range(20, 40)]
    path.write_text("\n".join([_CSV_HEADER] + rows) + "\n")
    assert read_headpose_csv(path).angles.shape == (round((39 / 25 + 0.12 + 0.04) * 120), 3)
    # Angles near +-180 (a camera-facing convention) are plausible: only the unwrapped
    # motion is judged.
    rows = [f"{i},{i / 25:.4f},1,{178 + 4 * (i % 2) - 360 * (i % 2)},0,0" for i in range(50)]
    path.write_text("\n".join([_CSV_HEADER] + rows) + "\n")
    assert np.isfinite(read_headpose_csv(path).angles).all()


_MOCAP_HEADER = ["Frame# Time pitch roll yaw tra_x tra_y tra_z", "deg deg deg mm mm mm"]


def _mocap_rows(n=100):
    return [f"{1000 + i} {i / 120:.4f} 1.0 2.0 3.0 1 2 3" for i in range(n)]


@pytest.mark.parametrize(
    "rows, message",
    [
        (
            _mocap_rows()[:8] + ["1008 0.1 abc 2 3 1 2 3"] + _mocap_rows()[9:],
            "non-numeric value 'abc' in column 'pitch', row 9",
        ),
        (
            _mocap_rows()[:8] + ["1008 0.1 1 2 1e300 1 2 3"] + _mocap_rows()[9:],
            "implausible head angle 1e+300 deg in column 'yaw', row 9",
        ),
        (
            _mocap_rows()[:8] + ["1008 0.1 1 -150 3 1 2 3"] + _mocap_rows()[9:],
            "implausible head rotation: roll -150.0 deg at 0.067 s is 152.0 deg",
        ),
        (
            _mocap_rows()[:-1] + ["1000000000000 0.1 1 2 3 1 2 3"],
            "motion gap too long: 8333333324.175 s of missing frames at 0.825 s (frame numbers "
            "jump from 1098 to 1000000000000",
        ),
        (_mocap_rows()[:5] + _mocap_rows()[4:], "frame numbers are not increasing"),
        (["abc 0.1 1 2 3 1 2 3"] + _mocap_rows(), "non-numeric value 'abc' in column 'Frame'"),
        ([r.rsplit(" ", 4)[0] for r in _mocap_rows()], "expected 8 columns, found 4"),
        ([], "no motion rows after the two header lines"),
    ],
    ids=lambda v: v if isinstance(v, str) else None,
)
def test_bad_mocap_head(tmp_path, rows, message):
    path = tmp_path / "u.txt"
    path.write_text("\n".join(_MOCAP_HEADER + rows) + "\n")
    with pytest.raises(BadInputError, match=re.escape(message)) as err:
        read_iemocap_head(path)
    assert err.value.path == path


def test_mocap_random_bytes_and_documented_finite_results(tmp_path):
    path = tmp_path / "u.txt"
    path.write_bytes(bytes(np.random.default_rng(0).integers(0, 256, 3000, dtype=np.uint8)))
    with pytest.raises(BadInputError) as err:
        read_iemocap_head(path)
    assert err.value.path == path
    # A short row (or a last row cut mid-way) is a dropped-marker frame, filled.
    rows = _mocap_rows()
    path.write_text("\n".join(_MOCAP_HEADER + rows[:10] + ["1010 0.1 1 2"] + rows[11:]) + "\n")
    head = read_iemocap_head(path)
    assert head.angles.shape == (100, 3) and head.filled_frames == 1
    path.write_text("\n".join(_MOCAP_HEADER + rows + ["1100 0.9 1"]) + "\n")
    assert read_iemocap_head(path).angles.shape == (101, 3)


_CHANNELS = ["Zrotation", "Xrotation", "Yrotation"]


def test_bad_bvh(tmp_path):
    data = np.zeros((60, 9))
    path = write_bvh(tmp_path / "a.bvh", {"Head": _CHANNELS}, data, 1e30)
    with pytest.raises(BadInputError, match="no valid 'Frame Time:'") as err:
        read_bvh(path)
    assert err.value.path == path
    flip = data.copy()
    flip[10:12, 7] = 175.0  # Head Xrotation: a two-frame tracking flip of the pitch
    path = write_bvh(tmp_path / "b.bvh", {"Head": _CHANNELS}, flip, 1 / 120)
    with pytest.raises(BadInputError, match=r"implausible head rotation: pitch 175\.0 deg"):
        read_bvh(path)
    path = write_bvh(tmp_path / "c.bvh", {"Head": _CHANNELS}, data, 1 / 120)
    text = path.read_text()
    path.write_text(text.replace("Frames: 60", "Frames: 999999999999"))
    with pytest.raises(BadInputError, match="truncated BVH: 'Frames: 999999999999' but 60 rows"):
        read_bvh(path)
    path.write_text(text[:-20])
    with pytest.raises(BadInputError, match="truncated BVH"):
        read_bvh(path)
    path.write_bytes(bytes(range(256)) * 4)
    with pytest.raises(BadInputError, match="unreadable BVH"):
        read_bvh(path)


@pytest.mark.parametrize("max_gap_s", [-1.0, float("nan")])
def test_bad_gap_limit(max_gap_s):
    with pytest.raises(ValueError, match="max_gap_s"):
        fill_gaps(np.zeros((5, 3)), 120.0, max_gap_s)
