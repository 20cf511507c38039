"""Photo folders: reading photos with their EXIF focal lengths, and writing them from a rendered scene.

A camera gives a folder of JPEGs whose EXIF says the focal length in millimetres and, on most
cameras, the sensor's pixel density (FocalPlaneXResolution), which together give the focal
length in pixels; phones often give only the 35 mm equivalent focal length. `export_photos`
writes a rendered scene as exactly such a folder (the exact focal length and nothing else),
so the photo path can be trained and tested on what a user would give it.
"""

from __future__ import annotations

import logging
import re
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path

import numpy as np
from PIL import Image, ImageOps, UnidentifiedImageError
from PIL.TiffImagePlugin import IFDRational

from coralmeter.errors import CoralmeterError
from coralmeter.io.atomic import atomic_dir
from coralmeter.io.scene import load_scene

logger = logging.getLogger(__name__)

PHOTO_SUFFIXES: tuple[str, ...] = (".jpg", ".jpeg", ".png")
"""File endings read as photos (any case)."""
EXPORT_FORMATS: tuple[str, ...] = ("jpg", "png")
"""Formats `export_photos` writes."""

EXIF_IFD = 0x8769
FOCAL_LENGTH = 0x920A
FOCAL_PLANE_X_RESOLUTION = 0xA20E
FOCAL_PLANE_Y_RESOLUTION = 0xA20F
FOCAL_PLANE_RESOLUTION_UNIT = 0xA210
FOCAL_LENGTH_35MM = 0xA405
PIXEL_X_DIMENSION = 0xA002
MAKE = 0x010F
MODEL = 0x0110
ORIENTATION = 0x0112

MM_PER_UNIT = {2: 25.4, 3: 10.0, 4: 1.0, 5: 0.001}
"""FocalPlaneResolutionUnit: inch, centimetre, and the millimetre and micrometre some cameras write."""
FULL_FRAME_MM = 36.0
"""The long side of a 35 mm film frame: FocalLengthIn35mmFilm is a focal length for this width."""
EXPORT_SENSOR_MM = 36.0
"""Long side of the sensor `export_photos` writes (so the 35 mm equivalent is the true focal length)."""
EXPORT_MAKE = "coralmeter"
EXPORT_MODEL = "render"


@dataclass
class Photo:
    """One photo of a folder.

    Attributes:
        path: the file.
        width: width in pixels, EXIF orientation applied.
        height: height in pixels, EXIF orientation applied.
        focal_px: focal length in pixels from EXIF, or None when EXIF does not give it.
    """

    path: Path
    width: int
    height: int
    focal_px: float | None

    def load(self) -> np.ndarray:
        """The photo as RGB, EXIF orientation applied.

        Shape:
            returns: (height, width, 3) uint8.

        Raises:
            CoralmeterError: naming the file when it cannot be decoded.
        """
        try:
            with Image.open(self.path) as image:
                upright = ImageOps.exif_transpose(image)
                return np.asarray(upright.convert("RGB"))
        except (OSError, SyntaxError, ValueError) as error:
            raise CoralmeterError(f"cannot read the photo {self.path} ({type(error).__name__}: {error}): "
                                  "re-export it as JPEG or PNG, or remove it") from error


def _natural_key(path: Path) -> list:
    """Sort key that orders digit runs by value (IMG_2 before IMG_10)."""
    return [(0, int(part), part) if part.isdigit() else (1, 0, part.lower())
            for part in re.split(r"(\d+)", path.name) if part]


def read_photos(folder: str | Path) -> list[Photo]:
    """JPEG/PNG photos of a folder (sorted by natural name order: 2 before 10; hidden files skipped).

    EXIF focal length in pixels from FocalLength with FocalPlaneXResolution/FocalPlaneResolutionUnit,
    else FocalLengthIn35mmFilm (36 mm across the long side). Every photo is decoded once
    (JPEGs at an eighth of their size, which is quick), so a broken file is found here.

    Raises:
        CoralmeterError: for a missing folder, a folder without photos, or an unreadable photo (named).
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise CoralmeterError(f"photo folder {folder} does not exist: give the folder holding the colony's photos")
    # Hidden files are no photos: macOS leaves "._IMG_1.jpg" companions on shared drives.
    paths = sorted((path for path in folder.iterdir()
                    if path.is_file() and path.suffix.lower() in PHOTO_SUFFIXES and not path.name.startswith(".")),
                   key=_natural_key)
    if not paths:
        raise CoralmeterError(f"no photos in {folder}: photos are read from {', '.join(PHOTO_SUFFIXES)} files")
    photos = [_read_photo(path) for path in paths]
    known = sum(photo.focal_px is not None for photo in photos)
    logger.info("read %d photos from %s (%d with an EXIF focal length)", len(photos), folder, known)
    return photos


def _read_photo(path: Path) -> Photo:
    try:
        with Image.open(path) as image:
            width, height = image.size
            exif = image.getexif()
            image.draft("RGB", (max(width // 8, 1), max(height // 8, 1)))
            image.load()
    except (OSError, SyntaxError, ValueError, UnidentifiedImageError) as error:
        raise CoralmeterError(f"cannot read the photo {path} ({type(error).__name__}: {error}): "
                              "re-export it as JPEG or PNG, or remove it") from error
    focal = exif_focal_px(exif, width, height)
    # Orientations 5 to 8 turn the picture a quarter: the stored width is the shown height.
    if exif.get(ORIENTATION, 1) in (5, 6, 7, 8):
        width, height = height, width
    return Photo(path=path, width=width, height=height, focal_px=focal)


def exif_focal_px(exif: Image.Exif, width: int, height: int) -> float | None:
    """Focal length in pixels from EXIF, for an image stored ``width`` x ``height``; None when unknown.

    FocalLength over the focal plane's pixel pitch is exact; when the image was scaled after
    it was taken (PixelXDimension differs from ``width``), the pitch is scaled with it. The 35 mm
    equivalent is a fallback: it assumes the frame's long side spans 36 mm.
    """
    ifd = exif.get_ifd(EXIF_IFD)
    focal_mm = _positive(ifd.get(FOCAL_LENGTH))
    resolution = _positive(ifd.get(FOCAL_PLANE_X_RESOLUTION))
    # EXIF's default unit is the inch.
    unit = MM_PER_UNIT.get(_positive(ifd.get(FOCAL_PLANE_RESOLUTION_UNIT, 2)))
    if focal_mm is not None and resolution is not None and unit is not None:
        focal_px = focal_mm * resolution / unit
        recorded_width = _positive(ifd.get(PIXEL_X_DIMENSION))
        if recorded_width is not None and recorded_width != width:
            focal_px *= width / recorded_width
        return focal_px
    focal_35mm = _positive(ifd.get(FOCAL_LENGTH_35MM))
    if focal_35mm is not None:
        return focal_35mm / FULL_FRAME_MM * max(width, height)
    return None


def _positive(value) -> float | None:
    try:
        number = float(value)
    except (TypeError, ValueError, ZeroDivisionError):
        return None
    return number if np.isfinite(number) and number > 0 else None


def export_photos(scene_dir: str | Path, out_dir: str | Path, image_format: str = "jpg",
                  quality: int = 95) -> list[Path]:
    """Write a rendered scene's colour images as a camera's photos: EXIF focal length, and nothing else.

    EXIF holds the focal length exactly (FocalLength with FocalPlaneX/YResolution, so
    `read_photos` recovers ``fl_x``) and a Make/Model; no masks, depth or cameras are written,
    which is what a user's camera gives. The photos keep their images' names
    (``images/007.png`` becomes ``007.jpg``). The sensor is taken as 36 mm across the long
    side, so FocalLengthIn35mmFilm holds the same focal length, rounded to a millimetre as
    EXIF has it. An existing ``out_dir`` is replaced; the
    folder is written atomically.

    Args:
        scene_dir: a scene folder with colour images (rendered without ``--no-rgb``).
        out_dir: the photo folder to write.
        image_format: "jpg" or "png".
        quality: JPEG quality, 1-100.

    Returns:
        The photos' paths, in frame order.

    Raises:
        CoralmeterError: for a bad format or quality, a scene without images, or cameras with
            non-square pixels (EXIF holds one focal length).
    """
    if image_format not in EXPORT_FORMATS:
        raise CoralmeterError(f"unknown photo format {image_format!r}: choose one of {', '.join(EXPORT_FORMATS)}")
    if not 1 <= quality <= 100:
        raise CoralmeterError(f"JPEG quality must be 1-100, got {quality}")
    scene = load_scene(scene_dir)
    if any(frame.image_path is None for frame in scene.frames):
        raise CoralmeterError(f"{scene.root} has frames without colour images: render it without --no-rgb")
    names = [f"{frame.image_path.stem}.{image_format}" for frame in scene.frames]
    if len(set(names)) != len(names):
        raise CoralmeterError(f"{scene.root}: two frames' images share a name stem, which one photo folder cannot hold")
    out_dir = Path(out_dir)
    with atomic_dir(out_dir) as folder:
        for frame, name in zip(scene.frames, names):
            camera = frame.camera
            if not np.isclose(camera.fl_x, camera.fl_y, rtol=1e-6):
                raise CoralmeterError(f"{frame.image_path}: fl_x {camera.fl_x:g} and fl_y {camera.fl_y:g} differ, "
                                      "but a photo's EXIF holds one focal length (square pixels)")
            image = Image.fromarray(frame.load_image())
            exif = _camera_exif(camera.fl_x, camera.width, camera.height)
            if image_format == "jpg":
                image.save(folder / name, format="JPEG", quality=quality, exif=exif)
            else:
                image.save(folder / name, format="PNG", exif=exif)
    logger.info("exported %d photos of %s to %s", len(names), scene.root, out_dir)
    return [out_dir / name for name in names]


def _camera_exif(focal_px: float, width: int, height: int) -> Image.Exif:
    """EXIF of a camera whose sensor is `EXPORT_SENSOR_MM` across the long side, with this focal length."""
    long_side = max(width, height)
    exif = Image.Exif()
    exif[MAKE] = EXPORT_MAKE
    exif[MODEL] = EXPORT_MODEL
    ifd = exif.get_ifd(EXIF_IFD)
    # Pixels per centimetre as an exact fraction, so FocalLength carries all the rounding.
    resolution = Fraction(10 * long_side) / Fraction(EXPORT_SENSOR_MM).limit_denominator(1000)
    focal_mm = Fraction(focal_px * 10 / float(resolution)).limit_denominator(1_000_000)
    for tag in (FOCAL_PLANE_X_RESOLUTION, FOCAL_PLANE_Y_RESOLUTION):
        ifd[tag] = IFDRational(resolution.numerator, resolution.denominator)
    ifd[FOCAL_PLANE_RESOLUTION_UNIT] = 3
    ifd[FOCAL_LENGTH] = IFDRational(focal_mm.numerator, focal_mm.denominator)
    ifd[FOCAL_LENGTH_35MM] = int(round(focal_px / long_side * FULL_FRAME_MM))
    return exif
