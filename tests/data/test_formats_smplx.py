"""SMPL-X parameter files (hmjax.data.formats.smplx): BEAT2 layout, head in the torso's frame.

Oracles: scipy's axis-angle rotations composed by hand along the SMPL kinematic chain
pelvis(0) -> spine1(3) -> spine2(6) -> spine3(9) -> neck(12) -> head(15) (vchoutas/smplx
joint order), and the hand-written angle decomposition of tests/reference.py.
"""

from __future__ import annotations

import re

import numpy as np
import pytest
from helpers.reference import pitch_yaw_roll
from scipy.spatial.transform import Rotation

from hmjax._util.errors import BadInputError
from hmjax.data.formats.bvh_file import angles_to_rotation, rotation_to_angles
from hmjax.data.formats.smplx import SMPLX_JOINT_NAMES, read_smplx_head, write_smplx_npz

PELVIS, SPINE1, SPINE2, SPINE3, NECK, HEAD = 0, 3, 6, 9, 12, 15
CHAIN = (PELVIS, SPINE1, SPINE2, SPINE3, NECK, HEAD)


def _random_rotvecs(rng, n: int, max_rad: float = 0.5) -> np.ndarray:
    """(n, 55, 3) axis-angle vectors of norm below ``max_rad`` (pelvis: any turn)."""
    axis = rng.normal(size=(n, 55, 3))
    axis /= np.linalg.norm(axis, axis=2, keepdims=True)
    rotvecs = axis * rng.uniform(0, max_rad, (n, 55, 1))
    rotvecs[:, PELVIS] = axis[:, PELVIS] * rng.uniform(0, np.pi, (n, 1))
    return rotvecs


def _rot(rotvecs: np.ndarray, joint: int) -> Rotation:
    return Rotation.from_rotvec(rotvecs[:, joint])


def _max_angle_deg(a: Rotation, b: Rotation) -> float:
    return float(np.degrees((a.inv() * b).magnitude()).max())


def test_joint_order_is_the_smplx_one():
    names = dict(enumerate(SMPLX_JOINT_NAMES))
    assert len(SMPLX_JOINT_NAMES) == 55
    assert [names[j] for j in CHAIN] == ["pelvis", "spine1", "spine2", "spine3", "neck", "head"]
    assert names[22] == "jaw" and names[25] == "left_index1" and names[54] == "right_thumb3"


def test_write_then_read_round_trip(tmp_path):
    rng = np.random.default_rng(0)
    n = 40
    rotvecs = _random_rotvecs(rng, n)
    path = write_smplx_npz(tmp_path / "1_wayne_0_1_1.npz", rotvecs, 30)
    with np.load(path, allow_pickle=False) as archive:
        assert sorted(archive.files) == sorted(
            ["poses", "trans", "betas", "expressions", "model", "gender", "mocap_frame_rate"]
        )
        np.testing.assert_array_equal(archive["poses"], rotvecs.reshape(n, 165))
        assert archive["poses"].shape == (n, 165) and archive["expressions"].shape == (n, 100)
        assert archive["trans"].shape == (n, 3) and archive["betas"].shape == (300,)
        assert float(archive["mocap_frame_rate"]) == 30.0 and str(archive["gender"]) == "neutral"
    assert [p.name for p in tmp_path.iterdir()] == [path.name]  # no temporary left

    head = read_smplx_head(path, fps=30, reference="neck")
    assert head.fps == 30.0 and head.source_fps == 30.0 and head.filled_frames == 0
    expected = _rot(rotvecs, HEAD).as_matrix()
    np.testing.assert_allclose(head.angles, pitch_yaw_roll(expected), atol=1e-9)


def test_head_in_torso_is_invariant_to_pelvis_and_spine(tmp_path):
    """Turning the pelvis, spine, legs and arms leaves the head in spine3's frame as it is;
    the head against the pelvis does change and is FK's $G_0^T G_{15}$."""
    rng = np.random.default_rng(1)
    n = 60
    rotvecs = _random_rotvecs(rng, n)
    base = read_smplx_head(write_smplx_npz(tmp_path / "a.npz", rotvecs, 30), fps=30)
    moved = _random_rotvecs(rng, n, max_rad=1.5)
    moved[:, [NECK, HEAD]] = rotvecs[:, [NECK, HEAD]]
    path = write_smplx_npz(tmp_path / "b.npz", moved, 30, trans=rng.normal(size=(n, 3)))
    turned = read_smplx_head(path, fps=30)
    assert _max_angle_deg(angles_to_rotation(base.angles), angles_to_rotation(turned.angles)) < 1e-6
    auto = read_smplx_head(path, fps=30, reference="auto")
    np.testing.assert_array_equal(auto.angles, turned.angles)

    def fk(joint: int) -> Rotation:
        g = Rotation.identity(n)
        for j in CHAIN[: CHAIN.index(joint) + 1]:
            g = g * _rot(moved, j)
        return g

    against_pelvis = angles_to_rotation(read_smplx_head(path, fps=30, reference="pelvis").angles)
    assert _max_angle_deg(against_pelvis, fk(PELVIS).inv() * fk(HEAD)) < 1e-6
    assert _max_angle_deg(against_pelvis, angles_to_rotation(turned.angles)) > 10.0
    oracle = fk(SPINE3).inv() * fk(HEAD)
    assert _max_angle_deg(angles_to_rotation(turned.angles), oracle) < 1e-6


def test_known_neck_and_head_rotations_compose_parent_first(tmp_path):
    """Neck 20 deg about x (a nod), head 30 deg about y (a turn): R = R_neck R_head, not
    the other order; the head alone turned by a rotation D changes R to R D."""
    n = 3
    rotvecs = np.zeros((n, 55, 3))
    rotvecs[:, NECK] = [np.radians(20.0), 0, 0]
    rotvecs[:, HEAD] = [0, np.radians(30.0), 0]
    rotvecs[:, SPINE3] = [0, 0, np.radians(45.0)]  # above the reference: no effect
    got = angles_to_rotation(
        read_smplx_head(write_smplx_npz(tmp_path / "k.npz", rotvecs, 30), fps=30).angles
    )
    neck = Rotation.from_euler("X", np.full((n, 1), 20.0), degrees=True)
    head = Rotation.from_euler("Y", np.full((n, 1), 30.0), degrees=True)
    assert _max_angle_deg(got, neck * head) < 1e-6
    assert _max_angle_deg(got, head * neck) > 1.0
    turn = Rotation.from_euler("Z", np.full((n, 1), 10.0), degrees=True)
    rotvecs[:, HEAD] = (head * turn).as_rotvec()
    after = angles_to_rotation(
        read_smplx_head(write_smplx_npz(tmp_path / "t.npz", rotvecs, 30), fps=30).angles
    )
    assert _max_angle_deg(after, neck * head * turn) < 1e-6
    # A pure head yaw reads as yaw only, with the documented sign (+ = to the head's left).
    rotvecs[:] = 0
    rotvecs[:, HEAD] = [0, np.radians(15.0), 0]
    yaw = read_smplx_head(write_smplx_npz(tmp_path / "y.npz", rotvecs, 30), fps=30).angles
    np.testing.assert_allclose(yaw, np.tile([0.0, 15.0, 0.0], (n, 1)), atol=1e-9)


def test_30_fps_is_resampled_to_120(tmp_path):
    n = 45
    t = np.arange(n) / 30.0
    curves = np.stack([10 * np.sin(np.pi * t), 20 * np.sin(0.5 * np.pi * t), 5 * t], axis=1)
    rotvecs = np.zeros((n, 55, 3))
    rotvecs[:, HEAD] = angles_to_rotation(curves).as_rotvec()
    rotvecs[:, PELVIS, 1] = np.linspace(0, 3, n)  # the body turns: no effect
    head = read_smplx_head(write_smplx_npz(tmp_path / "slow.npz", rotvecs, 30))
    assert head.source_fps == 30.0 and head.fps == 120.0
    assert head.angles.shape == (4 * n, 3)
    grid = np.arange(4 * n - 3) / 120.0  # the last 3 frames hold the last sample
    truth = np.stack([10 * np.sin(np.pi * grid), 20 * np.sin(0.5 * np.pi * grid), 5 * grid], 1)
    error = np.abs(head.angles[: 4 * n - 3] - truth).max()
    assert error < 0.02, f"max error {error:.4f} deg against the 120 fps curve"
    np.testing.assert_allclose(head.angles[::4], curves, atol=1e-9)


def test_other_layouts_read_the_same(tmp_path):
    """``body_pose`` (N, 63) or (N, 21, 3) with ``global_orient`` and ``fps``; AMASS SMPL-H
    ``poses`` (N, 156) with ``mocap_framerate``; SMPL (N, 72)."""
    rng = np.random.default_rng(2)
    n = 20
    rotvecs = _random_rotvecs(rng, n)
    want = read_smplx_head(write_smplx_npz(tmp_path / "beat2.npz", rotvecs, 60), fps=60).angles
    body = rotvecs[:, 1:22]
    layouts = {
        "fit": {"body_pose": body.reshape(n, 63), "global_orient": rotvecs[:, 0], "fps": 60},
        "fit3": {"body_pose": body, "global_orient": rotvecs[:, 0], "fps": np.array([60.0])},
        "amass": {"poses": rotvecs[:, :52].reshape(n, 156), "mocap_framerate": 60},
        "smpl": {"poses": rotvecs[:, :24].reshape(n, 72), "mocap_frame_rate": 60},
    }
    for name, arrays in layouts.items():
        path = tmp_path / f"{name}.npz"
        np.savez(path, **arrays)
        np.testing.assert_allclose(read_smplx_head(path, fps=60).angles, want, atol=1e-12)


def test_gaps_are_filled_on_the_chain_only(tmp_path):
    rng = np.random.default_rng(3)
    n = 60
    rotvecs = _random_rotvecs(rng, n)
    clean = read_smplx_head(write_smplx_npz(tmp_path / "c.npz", rotvecs, 30), fps=30)
    holes = rotvecs.copy()
    holes[10:15, NECK, 0] = np.nan
    holes[:, 20] = np.nan  # left_wrist: not on the head's chain
    filled = read_smplx_head(write_smplx_npz(tmp_path / "g.npz", holes, 30), fps=30)
    assert filled.filled_frames == 5
    np.testing.assert_allclose(filled.angles[:10], clean.angles[:10], atol=1e-12)
    np.testing.assert_allclose(filled.angles[15:], clean.angles[15:], atol=1e-12)
    holes[10:30, HEAD] = np.nan  # 20 frames at 30 fps: 0.67 s
    with pytest.raises(BadInputError, match=r"long\.npz: motion gap too long: 0\.667 s"):
        read_smplx_head(write_smplx_npz(tmp_path / "long.npz", holes, 30))
    assert read_smplx_head(tmp_path / "long.npz", max_gap_s=1.0).angles.shape == (240, 3)


def _bad_files(tmp_path):
    n = 5
    good = np.zeros((n, 55, 3))
    wild = good.copy()
    wild[2, NECK] = [7.0, 0.0, 0.0]
    inf = good.copy()
    inf[3, HEAD, 1] = np.inf
    (tmp_path / "text.npz").write_text("poses,trans\n0,0\n")
    (tmp_path / "pickle.npz").write_bytes(b"\x80\x04\x95\x10\x00\x00\x00\x00\x00\x00\x00}\x94.")
    np.save(tmp_path / "single.npy", good.reshape(n, 165))
    np.savez(tmp_path / "objects.npz", poses=np.array([{"a": 1}], dtype=object), fps=30)
    np.savez(tmp_path / "strings.npz", poses=np.array(["a"] * 165)[None], fps=30)
    np.savez(tmp_path / "empty.npz", poses=np.zeros((0, 165)), fps=30)
    cases = {
        "absent.npz": "missing file",
        "text.npz": r"not an \.npz file \(not a zip archive",
        "pickle.npz": r"not an \.npz file \(a pickle file",
        "single.npy": r"not an \.npz file",
        "objects.npz": r"key 'poses' holds pickled Python objects",
        "strings.npz": r"key 'poses' is not numeric",
        "empty.npz": r"'poses' has no frames",
    }
    writes = {
        "keys.npz": ({"poses": None, "expressions": np.zeros((n, 100))}, r"no pose key.*'poses'"),
        "norate.npz": (
            {"mocap_frame_rate": None},
            r"no frame rate: none of the keys \['mocap_frame_rate', 'mocap_framerate', 'fps'\]",
        ),
        "width.npz": ({"poses": np.zeros((n, 100))}, r"'poses' has shape \(5, 100\)"),
        "body.npz": ({"poses": None, "body_pose": np.zeros((n, 60))}, r"'body_pose' has shape"),
        "rate.npz": ({"mocap_frame_rate": -30}, r"frame rate 'mocap_frame_rate' is -30\.0"),
        "rates.npz": ({"mocap_frame_rate": [30, 60]}, r"frame rate .* has shape \(2,\)"),
    }
    for name, (extra, message) in writes.items():
        write_smplx_npz(tmp_path / name, good, 30, **extra)
        cases[name] = message
    write_smplx_npz(tmp_path / "wild.npz", wild, 30)
    cases["wild.npz"] = r"axis-angle rotation beyond a full turn .* first at frame 2"
    write_smplx_npz(tmp_path / "inf.npz", inf, 30)
    cases["inf.npz"] = r"infinite rotation value \(first at frame 3\)"
    nan = good.copy()
    nan[:, HEAD] = np.nan
    write_smplx_npz(tmp_path / "nan.npz", nan, 30)
    cases["nan.npz"] = r"no valid head-motion frame"
    return cases


def test_bad_files_are_refused_naming_the_file(tmp_path):
    for name, message in _bad_files(tmp_path).items():
        with pytest.raises(BadInputError, match=rf"{re.escape(name)}: {message}") as err:
            read_smplx_head(tmp_path / name)
        assert err.value.path == tmp_path / name


@pytest.mark.parametrize(
    "options, message",
    [
        ({"reference": "head"}, "reference must be one of"),
        ({"reference": "left_hip"}, "reference must be one of"),
        ({"fps": 0}, "fps must be"),
        ({"max_gap_s": -1}, "max_gap_s"),
    ],
)
def test_bad_options_are_the_callers_error(tmp_path, options, message):
    path = write_smplx_npz(tmp_path / "a.npz", np.zeros((3, 55, 3)), 30)
    with pytest.raises(ValueError, match=message) as info:
        read_smplx_head(path, **options)
    assert not isinstance(info.value, BadInputError)


def test_writer_refuses_what_it_cannot_write(tmp_path):
    with pytest.raises(ValueError, match=r"w\.npz: local_rotvecs must be \(N, 55, 3\)"):
        write_smplx_npz(tmp_path / "w.npz", np.zeros((3, 24, 3)), 30)
    with pytest.raises(ValueError, match="fps must be positive"):
        write_smplx_npz(tmp_path / "w.npz", np.zeros((3, 55, 3)), 0)
    with pytest.raises(ValueError, match="pickling"):
        write_smplx_npz(tmp_path / "w.npz", np.zeros((3, 55, 3)), 30, meta={"a": 1})
    assert not list(tmp_path.iterdir())


def test_angles_match_the_bvh_convention_helpers():
    rng = np.random.default_rng(4)
    angles = rng.uniform([-40, -70, -35], [40, 70, 35], (50, 3))
    np.testing.assert_allclose(rotation_to_angles(angles_to_rotation(angles)), angles, atol=1e-9)
