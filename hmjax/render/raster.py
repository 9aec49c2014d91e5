"""Flat-shaded software rendering of the head: project, cull, shade, paint far to near.

One :class:`PanelRenderer` draws one panel (one head) per call: the head's vertices are
turned by $R = R_z(\\mathrm{roll}) R_y(\\mathrm{yaw}) R_x(\\mathrm{pitch})$ about the neck
pivot, projected by a pinhole camera on the +z axis looking at the face (so the head's left,
+x, is on the viewer's right), back faces are culled, and each polygon gets one colour from
a fixed light (Lambert plus ambient). Polygons are filled by Pillow's scan converter, which
is C code: painting is the painter's algorithm, exact here because the skull is convex
(its visible faces never overlap) and is painted first, and a feature face (nose, eyes,
ears, ...) is dropped when the skull lies between it and the camera (a ray-ellipsoid test
in head coordinates). Drawing at ``supersample`` times the size and box-filtering down gives
anti-aliased edges.
"""

from __future__ import annotations

import numpy as np
from PIL import Image, ImageDraw, ImageFont
from scipy.spatial.transform import Rotation

from hmjax.render.head import PIVOT, SKULL_RADII, HeadMesh, body_mesh, head_mesh

__all__ = ["PanelRenderer", "rotation_matrices"]

LIGHT = np.array([0.0, 0.6, 1.0]) / np.linalg.norm([0.0, 0.6, 1.0])  # from above the camera
AMBIENT, DIFFUSE = 0.38, 0.62
BACKGROUND = ((0.86, 0.88, 0.91), (0.62, 0.66, 0.72))  # top, bottom


def rotation_matrices(angles: np.ndarray) -> np.ndarray:
    """(N, 3) degrees (pitch, yaw, roll) -> (N, 3, 3) ``Rz(roll) Ry(yaw) Rx(pitch)``."""
    a = np.asarray(angles, dtype=np.float64).reshape(-1, 3)
    return Rotation.from_euler("ZYX", a[:, [2, 1, 0]], degrees=True).as_matrix()


class PanelRenderer:
    """Draws the head of one panel of ``width`` x ``height`` pixels.

    Args:
        width, height: panel size in pixels.
        mesh: the head (default :func:`hmjax.render.head.head_mesh`).
        body: the static neck and shoulders (default :func:`~hmjax.render.head.body_mesh`;
            ``False`` leaves them out).
        label: text drawn at the top of the panel.
        supersample: drawing scale before the box filter (1 = no anti-aliasing).
    """

    def __init__(
        self,
        width: int,
        height: int,
        mesh: HeadMesh | None = None,
        body: HeadMesh | bool | None = None,
        label: str | None = None,
        supersample: int = 2,
    ):
        self.width, self.height, self.ss = int(width), int(height), int(supersample)
        self.mesh = head_mesh() if mesh is None else mesh
        w, h = self.width * self.ss, self.height * self.ss
        # Camera on +z looking at the face; the view spans y in about [-2.1, 1.3].
        self.eye = np.array([0.0, -0.4, 8.0])
        self.focal = min(h / 3.5, w / 3.2) * self.eye[2]
        self.centre = np.array([w / 2.0, h / 2.0])
        mesh = self.mesh
        self._normals = mesh.normals()
        self._centroids = mesh.centroids()
        self._rgb = mesh.colors
        self._surface = mesh.surface
        self._features = np.flatnonzero(~mesh.surface)
        self._skull = np.flatnonzero(mesh.surface)
        background = _gradient(w, h)
        if body is not False:
            self._paint(background, body_mesh() if body in (None, True) else body, np.eye(3))
        self.background = background
        self.label = label
        self._font = _font(max(12, self.height // 16)) if label else None

    def project(self, points: np.ndarray) -> np.ndarray:
        """(..., 3) world points -> (..., 2) pixel coordinates at the drawing scale."""
        d = points - self.eye
        depth = -d[..., 2]
        xy = d[..., :2] * (self.focal / depth)[..., None]
        return self.centre + xy * np.array([1.0, -1.0])

    def draw(self, rotation: np.ndarray) -> Image.Image:
        """The panel with the head turned by the (3, 3) ``rotation``; an RGB image."""
        image = self.background.copy()
        self._paint(image, self.mesh, rotation, head=True)
        if self.ss > 1:
            image = image.reduce(self.ss)
        if self.label:
            _label(image, self.label, self._font)
        return image

    def _paint(self, image: Image.Image, mesh: HeadMesh, rotation: np.ndarray, head=False):
        if head:
            normals, centroids, rgb = self._normals, self._centroids, self._rgb
        else:
            normals, centroids, rgb = mesh.normals(), mesh.centroids(), mesh.colors
        r = np.asarray(rotation, dtype=np.float64)
        pivot = PIVOT if head else np.zeros(3)
        vertices = (mesh.vertices - pivot) @ r.T + pivot
        centres = (centroids - pivot) @ r.T + pivot
        n = normals @ r.T
        view = self.eye - centres
        visible = np.einsum("ij,ij->i", n, view) > 0
        if head:
            # Features behind the skull (e.g. the far ear) are hidden by it.
            eye_local = (self.eye - PIVOT) @ r + PIVOT
            visible[self._features] &= ~_behind_skull(eye_local, centroids[self._features])
            skull = self._skull[visible[self._skull]]
            features = self._features[visible[self._features]]
            depth = np.linalg.norm(view[features], axis=1)
            order = np.concatenate([skull, features[np.argsort(-depth, kind="stable")]])
        else:
            # Part by part (neck, then shoulders), far to near within a part.
            order = np.flatnonzero(visible)
            far = -np.linalg.norm(view[order], axis=1)
            order = order[np.lexsort((far, mesh.parts[order]))]
        shade = AMBIENT + DIFFUSE * np.clip(n[order] @ LIGHT, 0.0, 1.0)
        colours = np.clip(rgb[order] * shade[:, None] * 255.0 + 0.5, 0, 255).astype(np.uint8)
        points = self.project(vertices[mesh.faces[order]]).reshape(len(order), 8)
        draw = ImageDraw.Draw(image)
        for xy, colour in zip(points.tolist(), map(tuple, colours.tolist()), strict=True):
            draw.polygon(xy, fill=colour)


def _behind_skull(eye: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Whether the segment eye -> point enters the skull ellipsoid before the point."""
    e = eye / SKULL_RADII
    d = points / SKULL_RADII - e
    a = np.einsum("ij,ij->i", d, d)
    b = 2.0 * d @ e
    c = e @ e - 1.0
    disc = b * b - 4 * a * c
    t = (-b - np.sqrt(np.maximum(disc, 0.0))) / (2 * a)
    return (disc > 0) & (t < 1.0 - 1e-6)


def _gradient(width: int, height: int) -> Image.Image:
    top, bottom = (np.asarray(c) * 255 for c in BACKGROUND)
    ramp = np.linspace(0.0, 1.0, height)[:, None]
    column = (top * (1 - ramp) + bottom * ramp).astype(np.uint8)[:, None, :]
    return Image.fromarray(np.ascontiguousarray(np.broadcast_to(column, (height, width, 3))))


def _font(size: int):
    try:
        return ImageFont.load_default(size=size)  # FreeType build of Pillow >= 10.1
    except (TypeError, OSError, ImportError):
        return ImageFont.load_default()


def _label(image: Image.Image, text: str, font) -> None:
    draw = ImageDraw.Draw(image)
    box = draw.textbbox((0, 0), text, font=font)
    w, h = box[2] - box[0], box[3] - box[1]
    pad = max(4, h // 3)
    x = (image.width - w) // 2
    y = pad
    draw.rounded_rectangle(
        (x - pad, y - pad // 2, x + w + pad, y + h + pad + pad // 2),
        radius=pad,
        fill=(30, 34, 40),
    )
    draw.text((x - box[0], y - box[1] + pad // 2), text, font=font, fill=(245, 245, 245))
