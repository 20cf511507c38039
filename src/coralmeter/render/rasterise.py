"""RGB images (and optionally z-buffer depth) with PyVista/VTK, offscreen.

One plotter is built per coral and reused for all its views: the mesh, material and 32
scene lights stay, only the camera moves. Scene lights are directional and fixed in the
world, so the lighting is consistent between views, as in the paper. Surface detail, ground,
backdrop and marker (`coralmeter.render.appearance`) are drawn here too, into the colour
images only: the z-buffer depth never sees the scenery.
"""

from __future__ import annotations

from types import TracebackType

import numpy as np
import trimesh

from coralmeter.io.scene import Camera
from coralmeter.render.appearance import MARKER_PAPER, Scenery, dome_colours, textured_surface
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
        config: material, lights, image size and surface detail.
        rng: draws the light elevations.
        centre: (3,) bounding sphere centre, for tight clipping planes.
        radius: bounding sphere radius.
        detail_rng: draws the surface detail (needed when ``config.texture > 0``).
        pixel_size: the smallest pixel footprint at the colony among the views, scene units
            (how finely the mesh is split for the detail; needed when ``config.texture > 0``).
    """

    def __init__(self, mesh: trimesh.Trimesh, config: RenderConfig, rng: np.random.Generator,
                 centre: np.ndarray, radius: float, detail_rng: np.random.Generator | None = None,
                 pixel_size: float | None = None):
        import pyvista as pv

        self._centre = np.asarray(centre, dtype=np.float64)
        self._radius = float(radius)
        self._scenery: Scenery | None = None
        self._scenery_actors: list = []
        vertices = np.asarray(mesh.vertices, dtype=np.float64)
        faces = np.asarray(mesh.faces, dtype=np.int64)
        colours = vertex_colors(mesh, config.default_color)
        normals = np.asarray(mesh.vertex_normals, dtype=np.float32)
        if config.texture > 0:
            if detail_rng is None or pixel_size is None:
                raise ValueError("surface detail (texture > 0) needs detail_rng and pixel_size")
            vertices, faces, normals, colours = textured_surface(vertices, faces, normals, colours, config.texture,
                                                                 pixel_size, detail_rng)
        polydata = pv.PolyData(vertices, np.c_[np.full(len(faces), 3), faces].ravel())
        polydata.point_data["RGB"] = colours
        polydata.point_data["Normals"] = normals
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

    def add_scenery(self, scenery: Scenery) -> None:
        """Draw the backdrop, ground and marker into the colour images from now on.

        Ground, dome and marker are unlit: their colours already hold their (constant) shading.
        """
        import pyvista as pv

        self._scenery = scenery
        self._plotter.renderer.set_background(tuple(channel / 255.0 for channel in scenery.colour))
        # No render here (each view renders anyway). Nearest first: opaque actors are drawn in the
        # order added, so what lies behind fails the depth test before it is shaded.
        if scenery.marker is not None and scenery.marker_texture is not None:
            half = 0.5 * scenery.marker.side * MARKER_PAPER
            self._add_square(scenery.marker.centre, half * scenery.marker.right, half * scenery.marker.up,
                             scenery.marker_texture)
        for layer in reversed(scenery.layers):
            self._add_square(layer.centre, np.array([layer.half_side, 0.0, 0.0]), np.array([0.0, layer.half_side, 0.0]),
                             layer.texture)
        if scenery.zenith is not None:
            dome = pv.Sphere(radius=scenery.reach, center=tuple(scenery.origin), theta_resolution=96,
                             phi_resolution=48)
            dome.point_data["RGB"] = dome_colours(dome.points, scenery.origin, scenery.colour, scenery.zenith)
            self._scenery_actors.append(self._plotter.add_mesh(dome, scalars="RGB", rgb=True, lighting=False,
                                                               show_scalar_bar=False, render=False))

    def _add_square(self, centre: np.ndarray, right: np.ndarray, up: np.ndarray, texture: np.ndarray) -> None:
        """An unlit textured square ``centre ± right ± up``; the texture's row 0 lies along ``+up``."""
        import pyvista as pv
        from vtkmodules.util.numpy_support import numpy_to_vtk
        from vtkmodules.vtkCommonDataModel import vtkImageData

        corners = np.stack([centre - right - up, centre + right - up, centre + right + up, centre - right + up])
        square = pv.PolyData(corners, np.array([4, 0, 1, 2, 3]))
        square.active_texture_coordinates = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]], np.float32)
        # Built by hand: pyvista.Texture(array) takes most of a second on a 2048² image. VTK's
        # first image row is at t = 0, hence the flip.
        rows, columns = texture.shape[:2]
        image = vtkImageData()
        image.SetDimensions(columns, rows, 1)
        image.GetPointData().SetScalars(numpy_to_vtk(np.ascontiguousarray(texture[::-1]).reshape(-1, 3), deep=True))
        wrapped = pv.Texture()
        wrapped.SetInputData(image)
        wrapped.interpolate = True
        wrapped.mipmap = True
        self._scenery_actors.append(self._plotter.add_mesh(square, texture=wrapped, lighting=False, render=False))

    def _set_anti_aliasing(self, enabled: bool) -> None:
        # FXAA is unsupported on EGL/OSMesa builds of VTK, so SSAA it is; never for the z-buffer.
        if enabled and not self._anti_aliased:
            self._plotter.enable_anti_aliasing("ssaa")
        elif not enabled and self._anti_aliased:
            self._plotter.disable_anti_aliasing()
        self._anti_aliased = enabled

    def _show_scenery(self, visible: bool) -> None:
        for actor in self._scenery_actors:
            actor.SetVisibility(visible)

    def _set_camera(self, camera: Camera, with_scenery: bool = False) -> None:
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
        far = along_axis + 1.01 * self._radius
        if with_scenery and self._scenery is not None:
            # The ground in view is at least the camera's height away; a quarter of it keeps the
            # near plane clear of the floor at the frame's bottom corners, and depth precision fine.
            height = float(camera.position[2] - self._scenery.ground_z)
            near = max(min(near, 0.25 * height), 1e-3 * self._radius)
            far = max(far, float(np.linalg.norm(camera.position - self._scenery.origin)) + 1.01 * self._scenery.reach)
        vtk_camera.SetClippingRange(near, far)
        self._plotter.render()

    def rgb(self, camera: Camera) -> np.ndarray:
        """The lit colour image of one view.

        Shape:
            returns: (H, W, 3) uint8; black background unless scenery was added.
        """
        self._set_anti_aliasing(self._anti_aliasing)
        self._show_scenery(True)
        self._set_camera(camera, with_scenery=True)
        return np.asarray(self._plotter.image)[:, :, :3].copy()

    def depth(self, camera: Camera) -> np.ndarray:
        """Z-depth from VTK's z-buffer, metric (scene units), 0 where there is no surface.

        Shape:
            returns: (H, W) float32.
        """
        self._set_anti_aliasing(False)
        self._show_scenery(False)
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
