"""RGB images (and optionally z-buffer depth) with PyVista/VTK, offscreen.

One plotter is built per coral and reused for all its views: the mesh, material and 32
scene lights stay, only the camera moves. Scene lights are directional and fixed in the
world, so the lighting is consistent between views, as in the paper.
"""

from __future__ import annotations

from types import TracebackType

import numpy as np
import trimesh

from coralmeter.io.scene import Camera
from coralmeter.render.base import RenderConfig


def light_directions(config: RenderConfig, rng: np.random.Generator) -> np.ndarray:
    """Unit vectors towards the scene lights: evenly spread azimuths, random elevations.

    Shape:
        returns: (config.lights, 3).
    """
    azimuth = rng.uniform(0.0, 2.0 * np.pi) + 2.0 * np.pi * np.arange(config.lights) / config.lights
    elevation = np.radians(rng.uniform(*config.light_elevation_range_deg, size=config.lights))
    return np.stack(
        [np.cos(elevation) * np.cos(azimuth), np.cos(elevation) * np.sin(azimuth), np.sin(elevation)], axis=1
    )


def vertex_colors(mesh: trimesh.Trimesh, default: tuple[int, int, int]) -> np.ndarray:
    """Per-vertex RGB of the mesh, or ``default`` everywhere when it has none.

    Shape:
        returns: (V, 3) uint8.
    """
    visual = mesh.visual
    if getattr(visual, "kind", None) == "vertex":
        colors = np.asarray(visual.vertex_colors)
        if colors.shape == (len(mesh.vertices), 4) or colors.shape == (len(mesh.vertices), 3):
            return np.ascontiguousarray(colors[:, :3], dtype=np.uint8)
    return np.tile(np.asarray(default, dtype=np.uint8), (len(mesh.vertices), 1))


class VtkRenderer:
    """A PyVista offscreen plotter holding one coral, rendering it from any camera.

    Use as a context manager so the render window is released. Render all the depth views
    before the colour views (or the other way round): switching anti-aliasing costs a pass.

    Args:
        mesh: the coral.
        config: material, lights and image size.
        rng: draws the light elevations.
        centre: (3,) bounding sphere centre, for tight clipping planes.
        radius: bounding sphere radius.
    """

    def __init__(self, mesh: trimesh.Trimesh, config: RenderConfig, rng: np.random.Generator,
                 centre: np.ndarray, radius: float):
        import pyvista as pv

        self._centre = np.asarray(centre, dtype=np.float64)
        self._radius = float(radius)
        faces = np.asarray(mesh.faces, dtype=np.int64)
        polydata = pv.PolyData(np.asarray(mesh.vertices, dtype=np.float64),
                               np.c_[np.full(len(faces), 3), faces].ravel())
        polydata.point_data["RGB"] = vertex_colors(mesh, config.default_color)
        polydata.point_data["Normals"] = np.asarray(mesh.vertex_normals, dtype=np.float32)
        polydata.point_data.active_normals_name = "Normals"
        # VTK first tries an X display and logs a warning for each plotter when there is none.
        with pv.vtk_verbosity("off"):
            self._plotter = pv.Plotter(off_screen=True, window_size=(config.width, config.height), lighting="none")
        self._plotter.set_background("black")
        self._plotter.disable_anti_aliasing()
        self._anti_aliasing = config.anti_aliasing
        self._anti_aliased = False
        self._plotter.add_mesh(
            polydata, scalars="RGB", rgb=True, ambient=config.ambient, diffuse=config.diffuse,
            specular=config.specular, specular_power=config.specular_power, opacity=1.0,
            interpolation="gouraud", show_scalar_bar=False,
        )
        distance = 10.0 * self._radius
        for direction in light_directions(config, rng):
            self._plotter.add_light(pv.Light(
                position=tuple(self._centre + distance * direction), focal_point=tuple(self._centre),
                intensity=config.light_intensity, light_type="scene light",
            ))
        self._plotter.renderer.camera_set = True
        self._plotter.show(auto_close=False)

    def _set_anti_aliasing(self, enabled: bool) -> None:
        # FXAA is unsupported on EGL/OSMesa builds of VTK, so SSAA it is; never for the z-buffer.
        if enabled and not self._anti_aliased:
            self._plotter.enable_anti_aliasing("ssaa")
        elif not enabled and self._anti_aliased:
            self._plotter.disable_anti_aliasing()
        self._anti_aliased = enabled

    def _set_camera(self, camera: Camera) -> None:
        if not (np.isclose(camera.cx, camera.width / 2) and np.isclose(camera.cy, camera.height / 2)
                and np.isclose(camera.fl_x, camera.fl_y)):
            raise ValueError("the VTK renderer needs a centred principal point and square pixels")
        vtk_camera = self._plotter.renderer.GetActiveCamera()
        matrix = camera.camera_to_world
        vtk_camera.SetPosition(*camera.position)
        vtk_camera.SetFocalPoint(*(camera.position + camera.forward))
        vtk_camera.SetViewUp(*matrix[:3, 1])
        vtk_camera.SetViewAngle(camera.fov_y_degrees)
        along_axis = float(np.dot(self._centre - camera.position, camera.forward))
        near = max(along_axis - 1.01 * self._radius, 1e-3 * self._radius)
        vtk_camera.SetClippingRange(near, along_axis + 1.01 * self._radius)
        self._plotter.render()

    def rgb(self, camera: Camera) -> np.ndarray:
        """The lit colour image of one view.

        Shape:
            returns: (H, W, 3) uint8, black background.
        """
        self._set_anti_aliasing(self._anti_aliasing)
        self._set_camera(camera)
        return np.asarray(self._plotter.image)[:, :, :3].copy()

    def depth(self, camera: Camera) -> np.ndarray:
        """Z-depth from VTK's z-buffer, metric (scene units), 0 where there is no surface.

        Shape:
            returns: (H, W) float32.
        """
        self._set_anti_aliasing(False)
        self._set_camera(camera)
        negative_z = self._plotter.get_image_depth(fill_value=np.nan, reset_camera_clipping_range=False)
        return np.nan_to_num(-np.asarray(negative_z, dtype=np.float64), nan=0.0).astype(np.float32)

    def close(self) -> None:
        """Release the render window."""
        self._plotter.close()

    def __enter__(self) -> "VtkRenderer":
        return self

    def __exit__(self, kind: type[BaseException] | None, value: BaseException | None,
                 traceback: TracebackType | None) -> None:
        self.close()
