"""Head-motion readers: IEMOCAP MOCAP_head, CSV at any rate, BVH in any channel order."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from corpus_fixtures import head_curves, write_bvh, write_headpose_csv, write_mocap_head
from reference import elementary_rotation, pitch_yaw_roll

from hmjax.features import BadInputError, fill_gaps, read_bvh, read_headpose_csv, read_iemocap_head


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
