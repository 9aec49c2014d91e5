"""Head-in-torso BVH reading (hmjax.data.formats.bvh, issue 14): reference joints, skeleton axes.

The oracle is forward kinematics written here with scipy: $G_j = L_{root} \\cdots L_j$ and
the head in the reference's frame $G_{ref}^T G_{head}$; the axis conversion is checked on
skeletons whose rest pose is a rotated copy of a canonical one (y up, facing +z).
"""

from __future__ import annotations

import itertools
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pytest
from helpers.reference import pitch_yaw_roll
from scipy.spatial.transform import Rotation

from hmjax._util.errors import BadInputError
from hmjax.data.formats.bvh import check_read_options, find_head_joint, read_bvh
from hmjax.data.formats.bvh_file import BVH_CHANNEL_ORDERS, angles_to_rotation, bvh_skeleton


class Joint(NamedTuple):
    name: str
    parent: str | None
    offset: tuple[float, float, float]


# A BEAT/ZEGGS-like upper body, centimetres, y up, facing +z, +x the skeleton's left.
BODY = (
    Joint("Hips", None, (0.0, 100.0, 0.0)),
    Joint("Spine", "Hips", (0.0, 10.0, 1.0)),
    Joint("Spine1", "Spine", (0.0, 10.0, 0.0)),
    Joint("Spine2", "Spine1", (0.0, 10.0, -1.0)),
    Joint("Neck", "Spine2", (0.0, 15.0, 0.0)),
    Joint("Neck1", "Neck", (0.0, 4.0, 0.0)),
    Joint("Head", "Neck1", (0.0, 8.0, 1.0)),
    Joint("LeftShoulder", "Spine2", (3.0, 12.0, 0.0)),
    Joint("LeftArm", "LeftShoulder", (12.0, 0.0, 0.0)),
    Joint("LeftForeArm", "LeftArm", (25.0, 0.0, 0.0)),
    Joint("RightShoulder", "Spine2", (-3.0, 12.0, 0.0)),
    Joint("RightArm", "RightShoulder", (-12.0, 0.0, 0.0)),
    Joint("RightForeArm", "RightArm", (-25.0, 0.0, 0.0)),
    Joint("LeftUpLeg", "Hips", (9.0, -5.0, 0.0)),
    Joint("LeftLeg", "LeftUpLeg", (0.0, -40.0, 0.0)),
    Joint("RightUpLeg", "Hips", (-9.0, -5.0, 0.0)),
    Joint("RightLeg", "RightUpLeg", (0.0, -40.0, 0.0)),
)
TORSO = ("Hips", "Spine", "Spine1", "Spine2")  # "auto" reads the head against Spine2
BELOW = ("Neck", "Neck1", "Head")


def _preorder(joints) -> list[Joint]:
    out = []

    def visit(parent):
        for j in joints:
            if j.parent == parent:
                out.append(j)
                visit(j.name)

    visit(None)
    return out


def write_skeleton_bvh(
    path: Path,
    joints,
    local: dict[str, Rotation],
    num_frames: int,
    *,
    fps: float = 120.0,
    orders: dict[str, str] | str = "ZXY",
    root_position: np.ndarray | None = None,
    axes: Rotation | None = None,
    nan: dict[str, slice] | None = None,
) -> Path:
    """A BVH of ``joints`` with the given local rotations (identity where absent).

    ``axes`` = Q rotates the whole rest pose: offsets Q o, local rotations Q L Q^T, root
    positions Q p (the same motion in a skeleton standing along Q e_y and facing Q e_z).
    Values have 10 decimals, so read-back rotations agree to ~1e-9 degrees.
    """
    joints = _preorder(joints)
    q = axes if axes is not None else Rotation.identity()
    lines = ["HIERARCHY"]
    columns = []
    depth = 0
    stack: list[str | None] = []
    for j in joints:
        while stack and stack[-1] != j.parent:
            stack.pop()
            depth -= 1
            lines.append("  " * depth + "}")
        pad = "  " * depth
        order = orders if isinstance(orders, str) else orders.get(j.name, "ZXY")
        offset = q.apply(np.array(j.offset))
        lines += [
            f"{pad}{'ROOT' if j.parent is None else 'JOINT'} {j.name}",
            f"{pad}{{",
            f"{pad}  OFFSET {offset[0]:.10f} {offset[1]:.10f} {offset[2]:.10f}",
        ]
        rot = local.get(j.name, Rotation.identity(num_frames))
        euler = (q * rot * q.inv()).as_euler(order, degrees=True)
        chans = [f"{a}rotation" for a in order]
        if j.parent is None:
            chans = ["Xposition", "Yposition", "Zposition", *chans]
            p = np.zeros((num_frames, 3)) if root_position is None else root_position
            euler = np.concatenate([q.apply(p), euler], axis=1)
        if nan and j.name in nan:
            euler = euler.copy()
            euler[nan[j.name], -3:] = np.nan
        columns.append(euler)
        lines.append(f"{pad}  CHANNELS {len(chans)} {' '.join(chans)}")
        if not any(k.parent == j.name for k in joints):
            end = q.apply([0.0, 5.0, 0.0])
            lines += [
                f"{pad}  End Site",
                f"{pad}  {{",
                f"{pad}    OFFSET {end[0]:.10f} {end[1]:.10f} {end[2]:.10f}",
                f"{pad}  }}",
            ]
        stack.append(j.name)
        depth += 1
    while depth:
        depth -= 1
        lines.append("  " * depth + "}")
    data = np.concatenate(columns, axis=1)
    lines += ["MOTION", f"Frames: {num_frames}", f"Frame Time: {1.0 / fps:.10f}"]
    lines += [" ".join("nan" if np.isnan(v) else f"{v:.10f}" for v in row) for row in data]
    path.write_text("\n".join(lines) + "\n")
    return path


def _random_rotations(rng, n: int, max_deg: float) -> Rotation:
    axis = rng.normal(size=(n, 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    return Rotation.from_rotvec(axis * np.radians(rng.uniform(0, max_deg, (n, 1))))


def _smooth_rotations(n: int, fps: float, seed: int, amplitude=(15.0, 25.0, 10.0)) -> Rotation:
    t = np.arange(n) / fps
    phase = np.random.default_rng(seed).uniform(0, 2 * np.pi, 3)
    angles = np.stack(
        [
            a * np.sin(2 * np.pi * f * t + p)
            for a, f, p in zip(amplitude, (0.4, 0.3, 0.5), phase, strict=True)
        ],
        axis=1,
    )
    return angles_to_rotation(angles)


def _base_motion(n: int, seed: int = 0) -> dict[str, Rotation]:
    rng = np.random.default_rng(seed)
    motion = {name: _random_rotations(rng, n, 170.0) for name in TORSO}
    motion |= {name: _random_rotations(rng, n, 25.0) for name in BELOW}
    motion |= {name: _random_rotations(rng, n, 60.0) for name in ("LeftArm", "RightArm")}
    return motion


def _as_rotation(angles: np.ndarray) -> Rotation:
    return angles_to_rotation(angles)


def _max_angle_deg(a: Rotation, b: Rotation) -> float:
    return float(np.degrees((a.inv() * b).magnitude()).max())


def _fk(local: dict[str, Rotation], joints, name: str, n: int) -> Rotation:
    """Global rotation of ``name``: local rotations from the root down (the FK oracle)."""
    by_name = {j.name: j for j in joints}
    chain = []
    while name is not None:
        chain.append(name)
        name = by_name[name].parent
    g = Rotation.identity(n)
    for k in reversed(chain):
        g = g * local.get(k, Rotation.identity(n))
    return g


def test_turning_the_body_leaves_head_in_torso_unchanged(tmp_path):
    """The issue's acceptance test, part 1: random root/spine rotations (and a walking root)
    change the head in the world but not the head in the torso, which is FK's
    $G_{Spine2}^T G_{Head}$."""
    n = 120
    rng = np.random.default_rng(1)
    motion = _base_motion(n)
    path_a = write_skeleton_bvh(tmp_path / "a.bvh", BODY, motion, n)
    turned = dict(motion) | {name: _random_rotations(rng, n, 180.0) for name in TORSO}
    walk = rng.normal(0, 50, (n, 3))
    path_b = write_skeleton_bvh(tmp_path / "b.bvh", BODY, turned, n, root_position=walk)

    a = _as_rotation(read_bvh(path_a, reference="auto").angles)
    b = _as_rotation(read_bvh(path_b, reference="auto").angles)
    assert _max_angle_deg(a, b) < 1e-6
    oracle = _fk(turned, BODY, "Spine2", n).inv() * _fk(turned, BODY, "Head", n)
    assert _max_angle_deg(b, oracle) < 1e-6
    named = _as_rotation(read_bvh(path_b, reference="Spine2", up="auto", forward="auto").angles)
    assert _max_angle_deg(named, oracle) < 1e-6
    # The test can fail: the head in the world (the whole chain) does change.
    world = ("Hips", "Spine", "Spine1", "Spine2", "Neck", "Neck1", "Head")
    world_a = _as_rotation(read_bvh(path_a, joint=world).angles)
    world_b = _as_rotation(read_bvh(path_b, joint=world).angles)
    assert _max_angle_deg(world_a, world_b) > 10.0
    assert _max_angle_deg(world_b, _fk(turned, BODY, "Head", n)) < 1e-6


def test_turning_the_head_changes_head_in_torso_by_exactly_that_rotation(tmp_path):
    """The acceptance test, part 2: the head joint turned by a known per-frame rotation D
    (L_head -> L_head D) gives R -> R D; a turned neck gives L_neck D L_neck1 L_head."""
    n = 96
    rng = np.random.default_rng(2)
    motion = _base_motion(n, seed=3)
    turn = _random_rotations(rng, n, 30.0)
    before = read_bvh(write_skeleton_bvh(tmp_path / "a.bvh", BODY, motion, n), reference="auto")
    head_turned = dict(motion) | {"Head": motion["Head"] * turn}
    after = read_bvh(write_skeleton_bvh(tmp_path / "b.bvh", BODY, head_turned, n), reference="auto")
    r_before, r_after = _as_rotation(before.angles), _as_rotation(after.angles)
    assert _max_angle_deg(r_after, r_before * turn) < 1e-6
    assert _max_angle_deg(r_after, r_before) > 5.0  # and it did change
    neck_turned = dict(motion) | {"Neck": motion["Neck"] * turn}
    neck = read_bvh(write_skeleton_bvh(tmp_path / "c.bvh", BODY, neck_turned, n), reference="auto")
    expected = motion["Neck"] * turn * motion["Neck1"] * motion["Head"]
    assert _max_angle_deg(_as_rotation(neck.angles), expected) < 1e-6


def _proper_axis_permutations() -> list[Rotation]:
    """The 24 rotations that map coordinate axes to coordinate axes."""
    out = []
    for perm in itertools.permutations(range(3)):
        for signs in itertools.product((1.0, -1.0), repeat=3):
            m = np.zeros((3, 3))
            m[list(perm), range(3)] = signs
            if np.linalg.det(m) > 0:
                out.append(Rotation.from_matrix(m))
    return out


def _axis_name(v: np.ndarray) -> str:
    k = int(np.argmax(np.abs(v)))
    return f"{'+' if v[k] > 0 else '-'}{'xyz'[k]}"


@pytest.mark.parametrize("index", range(24))
def test_rotated_rest_pose_gives_the_canonical_angles(tmp_path, index):
    """A skeleton standing along Q e_y and facing Q e_z (z up, facing -z or +x, ...), with
    ``up``/``forward`` "auto" or named, reads as the canonical skeleton."""
    q = _proper_axis_permutations()[index]
    n = 60
    motion = _base_motion(n, seed=4)
    canonical = read_bvh(write_skeleton_bvh(tmp_path / "c.bvh", BODY, motion, n), reference="auto")
    path = write_skeleton_bvh(tmp_path / "q.bvh", BODY, motion, n, axes=q)
    auto = read_bvh(path, reference="auto", up="auto", forward="auto")
    want = _as_rotation(canonical.angles)
    assert _max_angle_deg(_as_rotation(auto.angles), want) < 1e-6
    up, forward = _axis_name(q.apply([0, 1, 0])), _axis_name(q.apply([0, 0, 1]))
    named = read_bvh(path, reference="auto", up=up, forward=forward)
    assert _max_angle_deg(_as_rotation(named.angles), want) < 1e-6
    only_up = read_bvh(path, reference="auto", up=up, forward="auto")
    assert _max_angle_deg(_as_rotation(only_up.angles), want) < 1e-6
    if not q.approx_equal(Rotation.identity()):  # the conversion is needed at all
        raw = read_bvh(path, reference="auto")
        assert _max_angle_deg(_as_rotation(raw.angles), want) > 1.0


@pytest.mark.parametrize("q_index", [0, 5, 17])
@pytest.mark.parametrize("motion", ["pitch", "yaw", "roll"])
def test_pure_pitch_yaw_roll_have_the_documented_sign(tmp_path, motion, q_index):
    """Built from geometry in the skeleton's own axes (left L, up U, forward F): a nod
    turns the face (F) down, a yaw turns it toward L, a roll tilts the top (U) toward -L;
    each must read as +12 degrees of that angle only (module docstring)."""
    q = _proper_axis_permutations()[q_index]
    left, up, fwd = (q.apply(v) for v in np.eye(3))
    theta = np.radians(12.0)
    face, top = fwd, up
    if motion == "pitch":  # face down, about the left-right axis
        face = np.cos(theta) * fwd - np.sin(theta) * up
        top = np.cos(theta) * up + np.sin(theta) * fwd
    elif motion == "yaw":  # face to the head's left, about the vertical
        face = np.cos(theta) * fwd + np.sin(theta) * left
    else:  # top of the head to its right shoulder, about the facing axis
        top = np.cos(theta) * up - np.sin(theta) * left
    turn, _ = Rotation.align_vectors([face, top], [fwd, up])
    n = 4
    head = Rotation.from_matrix(np.repeat(turn.as_matrix()[None], n, axis=0))
    q_inv = q.inv()
    local = {"Head": q_inv * head * q}  # the writer applies Q L Q^T
    path = write_skeleton_bvh(tmp_path / "h.bvh", BODY, local, n, axes=q)
    angles = read_bvh(path, reference="auto", up="auto", forward="auto").angles
    expected = {"pitch": [12, 0, 0], "yaw": [0, 12, 0], "roll": [0, 0, 12]}[motion]
    np.testing.assert_allclose(angles, np.tile(expected, (n, 1)), atol=1e-6)
    # The hand-written decomposition of tests/reference.py agrees.
    matrices = angles_to_rotation(angles).as_matrix()
    np.testing.assert_allclose(pitch_yaw_roll(matrices), angles, atol=1e-9)


def test_reference_that_is_not_an_ancestor_is_refused(tmp_path):
    path = write_skeleton_bvh(tmp_path / "take.bvh", BODY, {}, 3)
    for reference in ("LeftArm", "Head", "RightLeg"):
        with pytest.raises(BadInputError, match=r"take\.bvh: reference joint .* not an ancestor"):
            read_bvh(path, reference=reference)
    with pytest.raises(BadInputError, match=r"take\.bvh: no joint named 'Chest'"):
        read_bvh(path, reference="Chest")
    with pytest.raises(BadInputError, match=r"take\.bvh: joint 'Hips' is a root"):
        read_bvh(path, joint="Hips", reference="auto")


def test_channel_orders_agree(tmp_path):
    """Each joint of the chain in another channel order: the same head-in-torso rotation."""
    n = 50
    motion = _base_motion(n, seed=5)
    first = read_bvh(write_skeleton_bvh(tmp_path / "zxy.bvh", BODY, motion, n), reference="Spine")
    want = _as_rotation(first.angles)
    chain = ("Spine1", "Spine2", "Neck", "Neck1", "Head")
    for shift in range(len(BVH_CHANNEL_ORDERS)):
        orders = {name: BVH_CHANNEL_ORDERS[(k + shift) % 6] for k, name in enumerate(chain)}
        path = write_skeleton_bvh(tmp_path / f"o{shift}.bvh", BODY, motion, n, orders=orders)
        got = _as_rotation(read_bvh(path, reference="Spine").angles)
        assert _max_angle_deg(got, want) < 1e-6, orders


def test_resampling_30_to_120_keeps_smooth_curves(tmp_path):
    """30 fps neck and head sinusoids, with the body turning, read on the 120 fps grid:
    4x the frames, within linear interpolation's error of the curve itself."""
    n = 90
    neck = _smooth_rotations(n, 30.0, seed=6, amplitude=(5.0, 8.0, 3.0))
    head = _smooth_rotations(n, 30.0, seed=7)
    spin = Rotation.from_euler("Y", np.linspace(0, 300, n)[:, None], degrees=True)
    motion = {"Neck": neck, "Head": head, "Hips": spin}
    path = write_skeleton_bvh(tmp_path / "slow.bvh", BODY, motion, n, fps=30.0)
    got = read_bvh(path, reference="auto")
    assert got.source_fps == 30.0 and got.fps == 120.0
    assert got.angles.shape == (4 * n, 3)
    fine = 4 * n
    neck_fine = _smooth_rotations(fine, 120.0, seed=6, amplitude=(5.0, 8.0, 3.0))
    expected = neck_fine * _smooth_rotations(fine, 120.0, seed=7)
    from hmjax.data.formats.bvh_file import rotation_to_angles

    truth = rotation_to_angles(expected)
    usable = slice(0, fine - 4)  # after the last 30 fps sample the reader holds the value
    error = np.abs(got.angles[usable] - truth[usable]).max()
    assert error < 0.05, f"max error {error:.4f} deg against the 120 fps curve"
    np.testing.assert_allclose(got.angles[::4], read_bvh(path, reference="auto", fps=30).angles)


def test_gaps_on_the_chain_are_filled_and_other_joints_do_not_matter(tmp_path):
    n = 120
    motion = _base_motion(n, seed=8)
    clean = read_bvh(write_skeleton_bvh(tmp_path / "c.bvh", BODY, motion, n), reference="auto")
    arm = write_skeleton_bvh(
        tmp_path / "arm.bvh", BODY, motion, n, nan={"LeftArm": slice(0, 120), "Hips": slice(3, 90)}
    )
    untouched = read_bvh(arm, reference="auto")
    assert untouched.filled_frames == 0
    np.testing.assert_allclose(untouched.angles, clean.angles, atol=1e-9)
    neck = write_skeleton_bvh(tmp_path / "neck.bvh", BODY, motion, n, nan={"Neck": slice(40, 50)})
    filled = read_bvh(neck, reference="auto")
    assert filled.filled_frames == 10
    np.testing.assert_allclose(filled.angles[:40], clean.angles[:40], atol=1e-9)
    long = write_skeleton_bvh(tmp_path / "long.bvh", BODY, motion, n, nan={"Neck1": slice(0, 60)})
    with pytest.raises(BadInputError, match=r"long\.bvh: motion gap too long: 0\.500 s"):
        read_bvh(long, reference="auto")
    short = {name: rotation[:30] for name, rotation in motion.items()}
    slow = write_skeleton_bvh(
        tmp_path / "slow.bvh", BODY, short, 30, fps=30.0, nan={"Head": slice(10, 12)}
    )
    resampled = read_bvh(slow, reference="auto")
    assert resampled.angles.shape == (120, 3)
    assert 8 <= resampled.filled_frames <= 12  # the output frames between source frames 9-12


def test_auto_reference_rule(tmp_path):
    """Parent of the top-most neck-named joint (Neck above Neck1 -> Spine2; neck_01 style
    names too), else the head's own parent."""
    n = 40
    motion = _base_motion(n, seed=9)
    path = write_skeleton_bvh(tmp_path / "beat.bvh", BODY, motion, n)
    auto = read_bvh(path, reference="auto").angles
    np.testing.assert_array_equal(auto, read_bvh(path, reference="Spine2").angles)
    assert np.abs(auto - read_bvh(path, reference="Neck").angles).max() > 1.0

    renamed = {"Neck": "neck_01", "Neck1": "neck_02", "Spine2": "spine_03"}
    rig = tuple(
        Joint(renamed.get(j.name, j.name), renamed.get(j.parent, j.parent), j.offset) for j in BODY
    )
    moved = {renamed.get(k, k): v for k, v in motion.items()}
    path = write_skeleton_bvh(tmp_path / "rig.bvh", rig, moved, n)
    np.testing.assert_allclose(read_bvh(path, reference="auto").angles, auto, atol=1e-9)

    no_neck = tuple(
        Joint(j.name, "Spine2" if j.name == "Head" else j.parent, j.offset)
        for j in BODY
        if j.name not in ("Neck", "Neck1")
    )
    path = write_skeleton_bvh(tmp_path / "short.bvh", no_neck, motion, n)
    np.testing.assert_array_equal(read_bvh(path, reference="auto").angles, read_bvh(path).angles)


def test_auto_axes_fallbacks_and_refusals(tmp_path):
    n = 20
    motion = _base_motion(n, seed=10)
    spine_only = tuple(j for j in BODY if j.name in TORSO + BELOW)
    path = write_skeleton_bvh(tmp_path / "spine.bvh", spine_only, motion, n)
    # No left/right pair: +z forward with the detected (+y) up, i.e. no conversion.
    np.testing.assert_allclose(
        read_bvh(path, reference="auto", up="auto", forward="auto").angles,
        read_bvh(path, reference="auto").angles,
        atol=1e-12,
    )
    z_up = Rotation.from_euler("X", 90, degrees=True)  # y -> z: stands on +z, faces -y
    path = write_skeleton_bvh(tmp_path / "zup.bvh", spine_only, motion, n, axes=z_up)
    with pytest.raises(BadInputError, match=r"zup\.bvh: cannot detect the forward axis.*\+z"):
        read_bvh(path, reference="auto", up="auto", forward="auto")
    tilted = Rotation.from_euler("X", 45, degrees=True)
    path = write_skeleton_bvh(tmp_path / "tilt.bvh", BODY, motion, n, axes=tilted)
    with pytest.raises(BadInputError, match=r"tilt\.bvh: cannot detect the up axis.*pass up="):
        read_bvh(path, reference="auto", up="auto")
    leaning = Rotation.from_euler("Z", 45, degrees=True)  # left-right axis between x and y
    path = write_skeleton_bvh(tmp_path / "lean.bvh", BODY, motion, n, axes=leaning)
    with pytest.raises(BadInputError, match=r"lean\.bvh: cannot detect the left axis"):
        read_bvh(path, reference="auto", up="+y", forward="auto")


@pytest.mark.parametrize(
    "left, right",
    [
        ("LeftShoulder", "RightShoulder"),
        ("lShldr", "rShldr"),
        ("l_shoulder", "r_shoulder"),
        ("b_l_shoulder", "b_r_shoulder"),
        ("L_Collar", "R_Collar"),
        ("shoulder.L", "shoulder.R"),
        ("mixamorig:LeftArm", "mixamorig:RightArm"),
    ],
)
def test_left_right_names_of_other_rigs(tmp_path, left, right):
    """One pair of side-named joints suffices to find the facing axis (here +x)."""
    rig = (
        *(j for j in BODY if j.name in TORSO + BELOW),
        Joint(left, "Spine2", (14.0, 12.0, 0.0)),
        Joint(right, "Spine2", (-14.0, 12.0, 0.0)),
    )
    n = 10
    motion = _base_motion(n, seed=11)
    canonical = read_bvh(write_skeleton_bvh(tmp_path / "c.bvh", rig, motion, n), reference="auto")
    facing_x = Rotation.from_euler("Y", 90, degrees=True)
    path = write_skeleton_bvh(tmp_path / "x.bvh", rig, motion, n, axes=facing_x)
    got = read_bvh(path, reference="auto", up="auto", forward="auto")
    assert _max_angle_deg(_as_rotation(got.angles), _as_rotation(canonical.angles)) < 1e-6


def test_skeleton_and_head_joint(tmp_path):
    path = write_skeleton_bvh(tmp_path / "take.bvh", BODY, {}, 2)
    skeleton = bvh_skeleton(path)
    order = [j.name for j in _preorder(BODY)]
    assert skeleton.names == tuple(order)
    by_name = {j.name: j for j in BODY}
    for k, name in enumerate(skeleton.names):
        parent = skeleton.parents[k]
        assert (skeleton.names[parent] if parent >= 0 else None) == by_name[name].parent
        np.testing.assert_allclose(skeleton.offsets[k], by_name[name].offset)
    assert skeleton.channels[0][:3] == ("Xposition", "Yposition", "Zposition")
    assert skeleton.num_channels == 6 + 3 * (len(BODY) - 1)
    assert skeleton.first_column[:3] == (0, 6, 9)
    np.testing.assert_allclose(skeleton.positions[skeleton.index("Head")], [0, 157, 1])
    assert find_head_joint(skeleton) == "Head"
    assert skeleton.path == path

    for name in ("head", "b_head", "Head_Jnt", "rig:Head", "mixamorig:Head", "CC_Base_Head"):
        assert find_head_joint(skeleton._replace(names=("Hips", name, "HeadEnd"))) == name
    with pytest.raises(BadInputError, match=r"take\.bvh: no head joint found.*HeadTop_End"):
        find_head_joint(skeleton._replace(names=("Hips", "Neck", "HeadTop_End")))
    with pytest.raises(BadInputError, match=r"several head joints"):
        find_head_joint(skeleton._replace(names=("Head", "b_head")))
    with pytest.raises(BadInputError, match=r"absent\.bvh: missing file"):
        bvh_skeleton(tmp_path / "absent.bvh")
    (tmp_path / "x.bvh").write_text("HIERARCHY\nROOT a\n{\n}\n}\nMOTION\n")
    with pytest.raises(BadInputError, match=r"x\.bvh: malformed BVH hierarchy: unmatched"):
        bvh_skeleton(tmp_path / "x.bvh")


@pytest.mark.parametrize(
    "options, message",
    [
        ({"up": "w"}, "up must be an axis"),
        ({"forward": "+yz"}, "forward must be an axis"),
        ({"up": "+y", "forward": "-y"}, "perpendicular"),
        ({"up": "z"}, "perpendicular"),  # forward None is +z
        ({"reference": ""}, "reference must be"),
        ({"reference": 3}, "reference must be"),
        ({"reference": "Spine", "joint": ("Neck", "Head")}, "single joint name"),
        ({"joint": ()}, "joint must be"),
    ],
)
def test_bad_options_are_the_callers_error(tmp_path, options, message):
    path = write_skeleton_bvh(tmp_path / "take.bvh", BODY, {}, 2)
    with pytest.raises(ValueError, match=message) as info:
        read_bvh(path, **options)
    assert not isinstance(info.value, BadInputError)
    with pytest.raises(ValueError, match=message):
        check_read_options(**options)
