"""Exact masks and z-depth by ray casting with Embree (the library behind trimesh's fast ray backend).

Embree is called directly rather than through ``trimesh.ray.ray_pyembree.RayMeshIntersector``:
that wrapper converts and normalises every ray in float64 and was measured 20x slower on
full images. Rays are built in float32 with the camera-frame direction ``(x, y, -1)``
(not normalised), so Embree's hit distance *is* the z-depth, and only the pixels inside the
projected bounding rectangle of the mesh's convex hull are cast.
"""

from __future__ import annotations

import numpy as np
import trimesh
from embreex import rtcore_scene
from embreex.mesh_construction import TriangleMesh
from scipy.spatial import ConvexHull, QhullError

from coralmeter.io.scene import Camera

_MISS_DISTANCE = 1e36
"""Embree reports a miss as a huge hit distance (1e37); anything beyond this is no hit."""


def camera_rays(camera: Camera, origin_shift: np.ndarray | None = None,
                window: tuple[int, int, int, int] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Float32 rays through pixel centres, row-major, scaled to unit camera-axis length.

    The same rays as `Camera.pixel_rays` but with directions scaled so that their component
    along the viewing axis is 1: the hit distance along such a ray is the z-depth.

    Args:
        camera: the view.
        origin_shift: subtracted from the camera position (the caster works in coordinates
            centred on the mesh, for float32 precision).
        window: pixel rectangle ``(row_start, row_stop, column_start, column_stop)``; default
            the whole image.

    Shape:
        returns: origin (3,) float32 and directions (rows*columns, 3) float32.
    """
    row_start, row_stop, column_start, column_stop = window or (0, camera.height, 0, camera.width)
    rotation = camera.camera_to_world[:3, :3].astype(np.float32)
    columns = np.arange(column_start, column_stop, dtype=np.float32)
    rows = np.arange(row_start, row_stop, dtype=np.float32)
    x = ((columns + 0.5 - camera.cx) / camera.fl_x).astype(np.float32)
    y = (-(rows + 0.5 - camera.cy) / camera.fl_y).astype(np.float32)
    directions = (x[None, :, None] * rotation[:, 0] + y[:, None, None] * rotation[:, 1] - rotation[:, 2]).reshape(-1, 3)
    origin = camera.position if origin_shift is None else camera.position - origin_shift
    return origin.astype(np.float32), np.ascontiguousarray(directions, dtype=np.float32)


class RaycastRenderer:
    """First-hit ray casting of one mesh into masks and z-depth maps.

    Args:
        mesh: the mesh; faces are hit from either side.
    """

    def __init__(self, mesh: trimesh.Trimesh):
        vertices = np.asarray(mesh.vertices, dtype=np.float64)
        self._shift = (vertices.min(axis=0) + vertices.max(axis=0)) / 2.0
        try:
            self._hull = vertices[ConvexHull(vertices).vertices]
        except (QhullError, ValueError):
            self._hull = vertices
        self._scene = rtcore_scene.EmbreeScene()
        # TriangleMesh registers the geometry with the scene, which keeps it alive.
        TriangleMesh(
            scene=self._scene,
            vertices=np.ascontiguousarray(vertices - self._shift, dtype=np.float32),
            indices=np.ascontiguousarray(mesh.faces, dtype=np.int32),
        )

    def window(self, camera: Camera) -> tuple[int, int, int, int] | None:
        """Pixel rectangle ``(row_start, row_stop, column_start, column_stop)`` holding the mesh.

        The mesh projects inside the projection of its convex hull, so pixels outside the
        hull vertices' bounding rectangle (plus one pixel) cannot be hit. None when the mesh
        is out of view.
        """
        pixels, depth = camera.project(self._hull)
        if np.any(depth <= 0):
            return 0, camera.height, 0, camera.width
        column_start = max(int(np.floor(pixels[:, 0].min())) - 1, 0)
        column_stop = min(int(np.ceil(pixels[:, 0].max())) + 1, camera.width)
        row_start = max(int(np.floor(pixels[:, 1].min())) - 1, 0)
        row_stop = min(int(np.ceil(pixels[:, 1].max())) + 1, camera.height)
        if column_start >= column_stop or row_start >= row_stop:
            return None
        return row_start, row_stop, column_start, column_stop

    def render_view(self, camera: Camera) -> tuple[np.ndarray, np.ndarray]:
        """Z-depth and mask of one view.

        Shape:
            returns: depth (H, W) float32 z-depth in scene units, 0 where no surface, and
            mask (H, W) bool, True where a pixel's centre ray hits the mesh.
        """
        depth = np.zeros((camera.height, camera.width), dtype=np.float32)
        window = self.window(camera)
        if window is not None:
            row_start, row_stop, column_start, column_stop = window
            origin, directions = camera_rays(camera, self._shift, window)
            distance = self._scene.run(np.broadcast_to(origin, directions.shape), directions, query="DISTANCE")
            distance = distance.reshape(row_stop - row_start, column_stop - column_start)
            depth[row_start:row_stop, column_start:column_stop] = np.where(distance < _MISS_DISTANCE, distance, 0.0)
        return depth, depth > 0
