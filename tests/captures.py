"""Rendered captures shared by the test folders."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
from PIL import Image

from coralmeter.render import RenderConfig, render_scene
from shapes import lobed_blob


def sharp_and_blurred_reef(root: Path, sigma: float = 2.0) -> tuple[Path, Path]:
    """A textured blob on the reef floor, 6 views of 160×120, and the same scene with every image blurred by
    ``sigma`` pixels: the two scene folders under ``root``."""
    import cv2

    lobed_blob(4).export(root / "blob.ply")
    sharp, blurred = root / "sharp", root / "blurred"
    render_scene(root / "blob.ply", sharp, RenderConfig(width=160, height=120, views=6, texture=1.0, background="reef"),
                 seed=2)
    shutil.copytree(sharp, blurred)
    for image in (blurred / "images").iterdir():
        Image.fromarray(cv2.GaussianBlur(np.asarray(Image.open(image).convert("RGB")), (0, 0), sigma)).save(image)
    return sharp, blurred
