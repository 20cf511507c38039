"""Contact sheets: a grid of labelled images in one PNG."""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np
from PIL import Image, ImageDraw

from coralmeter.errors import CoralmeterError
from coralmeter.io.atomic import atomic_path


def contact_sheet(images: Sequence[np.ndarray | Image.Image], labels: Sequence[str], path: str | Path,
                  columns: int | None = None) -> Path:
    """Write the images as a grid, each with its label in the top-left corner.

    Tiles are as large as the largest image; smaller images are centred on black.

    Args:
        images: (H, W, 3) or (H, W) uint8 arrays, or PIL images.
        labels: one label per image ("" for none).
        path: the PNG to write (atomically).
        columns: images per row; default a near-square grid.

    Returns:
        ``path``.
    """
    if len(images) != len(labels):
        raise CoralmeterError(f"contact sheet got {len(images)} images but {len(labels)} labels")
    if not images:
        raise CoralmeterError("contact sheet needs at least one image")
    tiles = [image.convert("RGB") if isinstance(image, Image.Image) else Image.fromarray(np.asarray(image)).convert("RGB")
             for image in images]
    columns = columns or int(np.ceil(np.sqrt(len(tiles))))
    rows = int(np.ceil(len(tiles) / columns))
    tile_width = max(tile.width for tile in tiles)
    tile_height = max(tile.height for tile in tiles)
    sheet = Image.new("RGB", (columns * tile_width, rows * tile_height))
    draw = ImageDraw.Draw(sheet)
    for index, (tile, label) in enumerate(zip(tiles, labels)):
        left = (index % columns) * tile_width
        top = (index // columns) * tile_height
        sheet.paste(tile, (left + (tile_width - tile.width) // 2, top + (tile_height - tile.height) // 2))
        if label:
            draw.text((left + 4, top + 3), label, fill=(255, 255, 255))
    path = Path(path)
    with atomic_path(path) as tmp:
        sheet.save(tmp, format="PNG")
    return path
