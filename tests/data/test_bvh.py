"""BVH export and import (hmjax.data.formats.bvh): round trips, an independent parser, orders."""

from __future__ import annotations

import itertools
import re

import numpy as np
import pytest
from helpers.corpus_fixtures import harmonic, write_wav
from helpers.corpus_fixtures import write_bvh as write_fixture_bvh
from helpers.reference import elementary_rotation, pitch_yaw_roll
from scipy.spatial.transform import Rotation

from hmjax.data.features import BadInputError
from hmjax.data.formats.bvh import read_bvh
from hmjax.data.formats.bvh_file import BVH_CHANNEL_ORDERS, write_bvh


def _head_angles(n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.uniform([-40, -70, -35], [40, 70, 35], size=(n, 3))


@pytest.mark.parametrize("order", BVH_CHANNEL_ORDERS)
def test_write_then_read_gives_the_angles_back(tmp_path, order):
    angles = _head_angles(240)
    path = write_bvh(tmp_path / "take.bvh", angles, 120.0, order=order)
    motion = read_bvh(path)
    assert motion.fps == 120.0 and motion.source_fps == 120.0
    assert motion.angles.shape == (240, 3) and motion.filled_frames == 0
    np.testing.assert_allclose(motion.angles, angles, atol=1e-4)


def test_independent_parser_reads_the_same_rotation(tmp_path):
    """The PyPI ``bvh`` parser + hand-written matrices (BVH: intrinsic, channel order)."""
    bvh = pytest.importorskip("bvh", reason="the dev extra installs the bvh package")
    angles = _head_angles(360, seed=1)
    path = write_bvh(tmp_path / "take.bvh", angles)
    mocap = bvh.Bvh(path.read_text())
    assert mocap.get_joints_names() == ["Root", "Neck", "Head"]
    assert mocap.nframes == 360 and mocap.frame_time == pytest.approx(1 / 120, rel=1e-6)
    assert mocap.joint_offset("Head") == (0.0, 10.0, 0.0)  # Y up
    channels = mocap.joint_channels("Head")
    assert channels == ["Zrotation", "Xrotation", "Yrotation"]  # ZXY, the default
    values = np.array(mocap.frames_joint_channels("Head", channels))
    r = np.eye(3)
    for k, name in enumerate(channels):
        r = r @ elementary_rotation(name[0], values[:, k])
    error = np.abs(pitch_yaw_roll(r) - angles).max()
    assert error < 0.01, f"round trip through the bvh package: max error {error:.2e} deg"
    neck = np.array(mocap.frames_joint_channels("Neck", mocap.joint_channels("Neck")))
    np.testing.assert_array_equal(neck, 0.0)


def test_single_angles_map_to_single_channels(tmp_path):
    """Pitch is the X rotation, yaw the Y rotation, roll the Z rotation (BVH axes)."""
    bvh = pytest.importorskip("bvh", reason="the dev extra installs the bvh package")
    angles = np.array([[12.5, 0, 0], [0, -20.0, 0], [0, 0, 7.25]])
    mocap = bvh.Bvh(write_bvh(tmp_path / "axes.bvh", angles).read_text())
    values = mocap.frames_joint_channels("Head", ["Xrotation", "Yrotation", "Zrotation"])
    np.testing.assert_allclose(values, angles, atol=1e-9)


@pytest.mark.parametrize("orders", [("XYZ",), ("XYZ", "YZX"), ("ZYX", "XZY")])
def test_other_channel_orders_are_read_as_the_same_rotation(tmp_path, orders):
    """A BVH written elsewhere in another order: compare rotation matrices (scipy oracle)."""
    rng = np.random.default_rng(2)
    n = 50
    joints = {f"J{i}": [f"{a}rotation" for a in order] for i, order in enumerate(orders)}
    euler = [np.round(rng.uniform(-45, 45, (n, 3)), 6) for _ in orders]
    data = np.concatenate([np.zeros((n, 6)), *euler], axis=1)
    path = write_fixture_bvh(tmp_path / "other.bvh", joints, data, 1 / 120)
    motion = read_bvh(path, joint=tuple(joints))
    expected = Rotation.identity(n)
    by_hand = np.eye(3)
    for order, e in zip(orders, euler, strict=True):
        expected = expected * Rotation.from_euler(order, e, degrees=True)  # intrinsic
        for k, axis in enumerate(order):
            by_hand = by_hand @ elementary_rotation(axis, e[:, k])
    got = Rotation.from_euler("ZYX", motion.angles[:, [2, 1, 0]], degrees=True).as_matrix()
    np.testing.assert_allclose(got, expected.as_matrix(), atol=1e-9)
    np.testing.assert_allclose(got, by_hand, atol=1e-9)


def test_other_frame_rates_are_resampled(tmp_path):
    t = np.arange(31) / 30.0
    angles = np.stack([10 * t, -5 * t, 2 * t], axis=1)
    motion = read_bvh(write_bvh(tmp_path / "slow.bvh", angles, fps=30.0))
    assert motion.source_fps == 30.0 and motion.angles.shape == (124, 3)
    grid = np.arange(124) / 120.0
    np.testing.assert_allclose(motion.angles[:, 0], np.interp(grid, t, 10 * t), atol=1e-4)


def test_folder_corpus_reads_exported_bvh(tmp_path):
    from hmjax.data.corpus import load_folder

    angles = _head_angles(96, seed=3) / 4
    write_wav(tmp_path / "u.wav", harmonic(160.0, 0.8)[0])
    write_bvh(tmp_path / "u.bvh", angles)
    corpus = load_folder(tmp_path, progress=False)
    np.testing.assert_allclose(corpus["u"].head, angles, atol=1e-4)


def test_bad_angles_are_refused_naming_the_file(tmp_path):
    good = _head_angles(10)
    nan = good.copy()
    nan[4, 1] = np.nan
    with pytest.raises(ValueError, match=r"nan\.bvh: 1 frame\(s\) with NaN/inf.*frame 4"):
        write_bvh(tmp_path / "nan.bvh", nan)
    with pytest.raises(ValueError, match=r"shape\.bvh: .*shape \(T, 3\).*\(10, 2\)"):
        write_bvh(tmp_path / "shape.bvh", good[:, :2])
    with pytest.raises(ValueError, match=r"empty\.bvh: .*\(0, 3\)"):
        write_bvh(tmp_path / "empty.bvh", np.zeros((0, 3)))
    with pytest.raises(ValueError, match="fps must be positive"):
        write_bvh(tmp_path / "fps.bvh", good, fps=0)
    with pytest.raises(ValueError, match="channel order 'XXY'"):
        write_bvh(tmp_path / "order.bvh", good, order="XXY")
    assert not list(tmp_path.iterdir())  # nothing half-written


def test_bad_files_are_refused_naming_the_file(tmp_path):
    path = write_bvh(tmp_path / "take.bvh", _head_angles(20))
    with pytest.raises(BadInputError, match=r"take\.bvh: no joint named 'Jaw'.*Root.*Head"):
        read_bvh(path, joint="Jaw")
    text = path.read_text()
    cut = tmp_path / "cut.bvh"
    cut.write_text(text[: len(text) - 40])  # the last row loses values
    with pytest.raises(BadInputError, match=r"cut\.bvh: truncated BVH: motion row 20 has"):
        read_bvh(cut)
    rows = tmp_path / "rows.bvh"
    rows.write_text("\n".join(text.splitlines()[:-5]) + "\n")  # whole rows missing
    with pytest.raises(BadInputError, match=r"rows\.bvh: truncated BVH: 'Frames: 20' but 15"):
        read_bvh(rows)
    header = tmp_path / "header.bvh"
    header.write_text(text[: text.index("MOTION") + 20])
    with pytest.raises(BadInputError, match=r"header\.bvh: no 'Frame Time:'"):
        read_bvh(header)
    words = tmp_path / "words.bvh"
    head, motion = text.split("Frame Time:")
    words.write_text(head + "Frame Time:" + motion.replace("0.000000", "zero", 1))
    with pytest.raises(BadInputError, match=r"words\.bvh: non-numeric motion value"):
        read_bvh(words)
    with pytest.raises(BadInputError, match=r"absent\.bvh: missing file"):
        read_bvh(tmp_path / "absent.bvh")


def test_every_permutation_is_a_writable_order():
    assert sorted(BVH_CHANNEL_ORDERS) == sorted("".join(p) for p in itertools.permutations("XYZ"))


@pytest.mark.parametrize(
    "edit, message",
    [
        (lambda t: re.sub(r"Frame Time:.*", "Frame Time: 1e30", t), r"no valid 'Frame Time:'"),
        (lambda t: re.sub(r"Frame Time:.*", "Frame Time: 0", t), r"no valid 'Frame Time:'"),
        (lambda t: re.sub(r"Frame Time:.*", "Frame Time: nan", t), r"no valid 'Frame Time:'"),
        (lambda t: t[: t.rindex("\n", 0, len(t) - 1)] + "\n" + _wild_row(t), r"beyond ±360°"),
    ],
    ids=["huge frame time", "zero frame time", "NaN frame time", "1e30 rotation"],
)
def test_corrupt_motion_values_are_refused(tmp_path, edit, message):
    text = write_bvh(tmp_path / "take.bvh", _head_angles(20)).read_text()
    bad = tmp_path / "bad.bvh"
    bad.write_text(edit(text))
    with pytest.raises(BadInputError, match=rf"bad\.bvh: .*{message}"):
        read_bvh(bad)


def _wild_row(text: str) -> str:
    """The last motion row with every value replaced by 1e30."""
    last = text.rstrip("\n").splitlines()[-1]
    return " ".join("1e30" for _ in last.split()) + "\n"
