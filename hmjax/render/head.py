"""The rendered head: a low-poly ellipsoid head with nose, eyes, brows, mouth and ears.

Coordinates are the BVH/head-angle frame of :mod:`hmjax.data.formats.bvh`: x to the head's left,
y up, z forward (out of the face); one unit is the half-height of the skull. The cranium is
the ellipsoid :data:`SKULL_RADII` around the origin; the head turns about :data:`PIVOT`
(the top of the neck, below and behind the centre), as a head does on the neck. The
features are convex pieces set on the skull's front surface, left-right symmetric, so a
yaw of +a and -a give mirror images. The neck and shoulders (:func:`body_mesh`) do not
move; they show where "straight ahead" is.

Faces are quadrilaterals or triangles (a triangle repeats its last vertex), each planar
and flat-coloured, listed counter-clockwise seen from outside. ``parts`` names what each
face belongs to, so a caller can recolour a part (:meth:`HeadMesh.recolor`), as the video
tests do to find the nose in decoded frames.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import NamedTuple

import numpy as np
from scipy.spatial import ConvexHull

__all__ = ["PIVOT", "SKULL_RADII", "HeadMesh", "body_mesh", "head_mesh"]

SKULL_RADII = np.array([0.78, 1.0, 0.88])
PIVOT = np.array([0.0, -0.78, -0.12])

COLORS = {
    "skin": (0.93, 0.75, 0.62),
    "hair": (0.33, 0.22, 0.15),
    "nose": (0.90, 0.66, 0.54),
    "eye": (0.97, 0.97, 0.95),
    "pupil": (0.12, 0.16, 0.28),
    "brow": (0.27, 0.18, 0.12),
    "mouth": (0.70, 0.33, 0.33),
    "ear": (0.91, 0.70, 0.58),
    "neck": (0.88, 0.69, 0.57),
    "shirt": (0.30, 0.42, 0.58),
}


class HeadMesh(NamedTuple):
    """Polygons of a mesh (see the module docstring for the conventions).

    Attributes:
        vertices: (V, 3) positions.
        faces: (F, 4) vertex indices, counter-clockwise from outside; a triangle repeats its
            last index.
        colors: (F, 3) RGB in [0, 1].
        parts: (F,) index into ``part_names``.
        part_names: names of the parts.
        surface: (F,) bool, faces of the skull ellipsoid itself (convex: drawn first, in
            any order); the other faces are features drawn over it, far to near.
    """

    vertices: np.ndarray
    faces: np.ndarray
    colors: np.ndarray
    parts: np.ndarray
    part_names: tuple[str, ...]
    surface: np.ndarray

    def recolor(self, colors: Mapping[str, tuple[float, float, float]]) -> HeadMesh:
        """A copy with the faces of each named part in a new RGB colour (0-1)."""
        out = self.colors.copy()
        for name, rgb in colors.items():
            if name not in self.part_names:
                raise ValueError(f"no part {name!r}; parts: {self.part_names}")
            out[self.parts == self.part_names.index(name)] = rgb
        return self._replace(colors=out)

    def normals(self, vertices: np.ndarray | None = None) -> np.ndarray:
        """(F, 3) unit face normals (Newell's diagonal form; planar faces)."""
        v = self.vertices if vertices is None else vertices
        f = self.faces
        n = np.cross(v[f[:, 2]] - v[f[:, 0]], v[f[:, 3]] - v[f[:, 1]])
        return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)

    def centroids(self, vertices: np.ndarray | None = None) -> np.ndarray:
        """(F, 3) face centres."""
        v = self.vertices if vertices is None else vertices
        return v[self.faces].mean(axis=1)


class _Builder:
    def __init__(self):
        self.vertices: list[np.ndarray] = []
        self.faces: list[np.ndarray] = []
        self.parts: list[np.ndarray] = []
        self.names: list[str] = []
        self.surface: list[np.ndarray] = []
        self.count = 0

    def add(self, vertices, faces, part, surface=False, inside=None):
        """Add polygons, turned so each faces away from ``inside`` (default: the centre)."""
        vertices = np.asarray(vertices, dtype=np.float64)
        faces = np.asarray(faces, dtype=np.int64)
        if faces.shape[1] == 3:
            faces = np.concatenate([faces, faces[:, 2:]], axis=1)
        centre = vertices.mean(axis=0) if inside is None else np.asarray(inside)
        v = vertices
        n = np.cross(v[faces[:, 2]] - v[faces[:, 0]], v[faces[:, 3]] - v[faces[:, 1]])
        flip = np.einsum("ij,ij->i", n, v[faces].mean(axis=1) - centre) < 0
        faces[flip] = faces[flip][:, ::-1]
        # Reversing (a, b, c, c) gives (c, c, b, a): keep the repeated index last.
        tri = faces[:, 0] == faces[:, 1]
        faces[tri] = faces[tri][:, [1, 2, 3, 3]]
        if part not in self.names:
            self.names.append(part)
        self.vertices.append(vertices)
        self.faces.append(faces + self.count)
        self.parts.append(np.full(len(faces), self.names.index(part)))
        self.surface.append(np.full(len(faces), surface))
        self.count += len(vertices)

    def mesh(self, colors: Mapping[str, tuple[float, float, float]]) -> HeadMesh:
        parts = np.concatenate(self.parts)
        names = tuple(self.names)
        return HeadMesh(
            np.concatenate(self.vertices),
            np.concatenate(self.faces),
            np.array([colors[names[p]] for p in parts], dtype=np.float64),
            parts,
            names,
            np.concatenate(self.surface),
        )


def _uv_ellipsoid(radii, n_lat: int, n_lon: int) -> tuple[np.ndarray, np.ndarray]:
    """Vertices and quads/triangles of an ellipsoid around the origin, front (+z) at lon 0.

    Longitudes are symmetric about the x = 0 plane, so the mesh is left-right symmetric.
    """
    theta = np.linspace(0.0, np.pi, n_lat + 1)[1:-1]  # rings, top to bottom
    phi = 2 * np.pi * (np.arange(n_lon) + 0.5) / n_lon  # offset: no seam at the front
    st, ct = np.sin(theta)[:, None], np.cos(theta)[:, None]
    ring = np.stack(
        [st * np.sin(phi), np.broadcast_to(ct, (n_lat - 1, n_lon)), st * np.cos(phi)], axis=-1
    ).reshape(-1, 3)
    vertices = np.concatenate([[[0, 1, 0]], ring, [[0, -1, 0]]]) * np.asarray(radii)
    idx = lambda i, j: 1 + i * n_lon + (j % n_lon)
    faces = []
    for j in range(n_lon):
        faces.append([0, idx(0, j), idx(0, j + 1), idx(0, j + 1)])
        last = len(vertices) - 1
        faces.append([idx(n_lat - 2, j), last, idx(n_lat - 2, j + 1), idx(n_lat - 2, j + 1)])
        for i in range(n_lat - 2):
            faces.append([idx(i, j), idx(i + 1, j), idx(i + 1, j + 1), idx(i, j + 1)])
    return vertices, np.asarray(faces)


def _hull(points) -> tuple[np.ndarray, np.ndarray]:
    points = np.asarray(points, dtype=np.float64)
    return points, ConvexHull(points).simplices


def _surface_point(x: float, y: float, lift: float = 0.0):
    """Front-surface point of the skull at (x, y), its frame (right, up, normal), lifted."""
    a = SKULL_RADII
    z = a[2] * np.sqrt(max(1e-6, 1 - (x / a[0]) ** 2 - (y / a[1]) ** 2))
    p = np.array([x, y, z])
    n = p / a**2
    n /= np.linalg.norm(n)
    side = np.cross([0.0, 1.0, 0.0], n)  # towards +x (the head's left)
    side /= np.linalg.norm(side)
    up = np.cross(n, side)
    return p + lift * n, np.stack([side, up, n])


def _placed(local: np.ndarray, x: float, y: float, lift: float) -> np.ndarray:
    """Local (u, v, w) points (u along +x, v up, w out of the face) set at (x, y)."""
    origin, frame = _surface_point(x, y, lift)
    return origin + np.asarray(local) @ frame


def _blob(radii, n_lat=6, n_lon=10) -> np.ndarray:
    return _uv_ellipsoid(radii, n_lat, n_lon)[0]


def head_mesh(detail: int = 1, colors: Mapping[str, tuple[float, float, float]] | None = None):
    """The head, in head coordinates (turns about :data:`PIVOT`).

    Args:
        detail: 1 (about 1,300 polygons) or 2 (finer skull, about 4,000).
        colors: part -> RGB (0-1) overrides of :data:`COLORS`.
    """
    palette = {**COLORS, **(colors or {})}
    b = _Builder()
    n_lat, n_lon = (18, 28) if detail <= 1 else (30, 48)
    verts, faces = _uv_ellipsoid(SKULL_RADII, n_lat, n_lon)
    centres = verts[faces].mean(axis=1)
    # Hairline: high at the front, down to the nape at the back.
    zr = centres[:, 2] / SKULL_RADII[2]
    hairline = np.interp(zr, [-1.0, -0.3, 0.45, 1.0], [-0.45, -0.05, 0.5, 0.5])
    hair = centres[:, 1] > hairline
    b.add(verts, faces[~hair], "skin", surface=True, inside=np.zeros(3))
    b.add(verts, faces[hair], "hair", surface=True, inside=np.zeros(3))
    # Nose: a wedge from the bridge to the tip, nostril wings at the base.
    nose = [
        (0.0, 0.10, 0.02),  # bridge
        (-0.05, 0.08, -0.02),
        (0.05, 0.08, -0.02),
        (0.0, -0.20, 0.24),  # tip
        (-0.06, -0.22, 0.16),
        (0.06, -0.22, 0.16),
        (-0.12, -0.27, 0.00),  # wings
        (0.12, -0.27, 0.00),
        (0.0, -0.30, 0.06),
        (0.0, -0.28, -0.04),
    ]
    b.add(*_hull(_placed(nose, 0.0, -0.05, -0.04)), "nose")
    for side in (-1.0, 1.0):
        x = 0.29 * side
        b.add(*_hull(_placed(_blob((0.14, 0.075, 0.05)), x, 0.10, 0.0)), "eye")
        b.add(*_hull(_placed(_blob((0.06, 0.06, 0.03)), x, 0.10, 0.045)), "pupil")
        brow = [(u, v, w) for u in (-0.14, 0.14) for v in (-0.022, 0.022) for w in (-0.02, 0.04)]
        b.add(*_hull(_placed(brow, 0.29 * side, 0.33, 0.0)), "brow")
        # Ear: a flat oval standing out from the side of the skull.
        ear = _blob((0.05, 0.2, 0.12)) + [side * (SKULL_RADII[0] - 0.01), 0.0, -0.08]
        b.add(*_hull(ear), "ear")
    b.add(*_hull(_placed(_blob((0.2, 0.045, 0.04)), 0.0, -0.5, -0.005)), "mouth")
    return b.mesh(palette)


def body_mesh(colors: Mapping[str, tuple[float, float, float]] | None = None) -> HeadMesh:
    """The neck and shoulders (they never move), in the same coordinates."""
    palette = {**COLORS, **(colors or {})}
    b = _Builder()
    angle = 2 * np.pi * (np.arange(16) + 0.5) / 16
    ring = np.stack([0.3 * np.sin(angle), np.zeros(16), 0.3 * np.cos(angle)], axis=1)
    neck = np.concatenate([ring + [0, -1.75, -0.15], ring + [0, PIVOT[1] + 0.1, -0.15]])
    b.add(*_hull(neck), "neck")
    shoulders, faces = _uv_ellipsoid((1.45, 0.5, 0.55), 10, 24)
    b.add(shoulders + [0, -2.05, -0.2], faces, "shirt", inside=[0, -2.05, -0.2])
    return b.mesh(palette)
