"""The render stage: a mesh -> a scene folder of RGB images, masks, depth maps and cameras."""

from coralmeter.render.base import DEPTH_BACKENDS, RenderConfig
from coralmeter.render.cameras import LAYOUTS, Layout, bounding_sphere, look_at, make_cameras
from coralmeter.io.scene import RENDER_KEY
from coralmeter.render.pipeline import RenderTimings, load_mesh, render_dataset, render_scene
from coralmeter.render.sheet import contact_sheet

__all__ = [
    "DEPTH_BACKENDS", "LAYOUTS", "Layout", "RENDER_KEY", "RenderConfig", "RenderTimings",
    "bounding_sphere", "contact_sheet", "load_mesh", "look_at", "make_cameras", "render_dataset", "render_scene",
]
