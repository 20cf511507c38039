"""contact_sheet: grid geometry, labels and bad input."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from coralmeter.errors import CoralmeterError
from coralmeter.render import contact_sheet


def test_grid_of_tiles(tmp_path):
    images = [np.full((20, 30, 3), 40 * index, dtype=np.uint8) for index in range(5)]
    images.append(np.zeros((10, 10), dtype=np.uint8))
    path = contact_sheet(images, [f"#{i}" for i in range(5)] + [""], tmp_path / "sheet.png", columns=3)
    sheet = np.asarray(Image.open(path))
    assert sheet.shape == (40, 90, 3)
    assert (sheet[15:20, 35:60] == 40).all()
    assert sheet[:12, :20].max() > 200


def test_labels_must_match_images(tmp_path):
    with pytest.raises(CoralmeterError, match="2 images but 1 labels"):
        contact_sheet([np.zeros((4, 4, 3), np.uint8)] * 2, ["a"], tmp_path / "sheet.png")
