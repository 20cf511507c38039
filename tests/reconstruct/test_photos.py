"""Photo folders: EXIF focal lengths read back exactly, natural order, orientation, and one-line errors."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from coralmeter.errors import CoralmeterError
from coralmeter.io.scene import load_scene
from coralmeter.reconstruct import photos as photo_io
from coralmeter.reconstruct.photos import Photo, export_photos, read_photos
from coralmeter.render import RenderConfig, render_scene
from shapes import lobed_blob


@pytest.fixture(scope="module")
def rendered(tmp_path_factory):
    root = tmp_path_factory.mktemp("photos")
    render_scene(lobed_blob(2), root / "scene", RenderConfig(width=64, height=48, views=4, texture=1.0,
                                                            background="reef"), seed=3)
    return load_scene(root / "scene")


@pytest.mark.parametrize("image_format", ["jpg", "png"])
def test_exported_photos_give_back_every_focal_length(tmp_path, rendered, image_format):
    paths = export_photos(rendered.root, tmp_path / "photos", image_format=image_format)
    assert [path.name for path in paths] == [f"{index:03d}.{image_format}" for index in range(4)]
    assert sorted(path.name for path in (tmp_path / "photos").iterdir()) == [path.name for path in paths]
    assert not [path for path in tmp_path.iterdir() if path.name.startswith(".")]
    photos = read_photos(tmp_path / "photos")
    assert [photo.path for photo in photos] == paths
    focals = [frame.camera.fl_x for frame in rendered.frames]
    assert len(set(focals)) == 4, "the render draws a field of view per view"
    for photo, frame, focal in zip(photos, rendered.frames, focals):
        assert (photo.width, photo.height) == (64, 48)
        assert photo.focal_px == pytest.approx(focal, rel=1e-3)
        image = photo.load()
        assert image.shape == (48, 64, 3) and image.dtype == np.uint8
        difference = np.abs(image.astype(int) - frame.load_image().astype(int))
        assert difference.max() == 0 if image_format == "png" else difference.mean() < 8


def test_photos_carry_only_what_a_camera_writes(tmp_path, rendered):
    path = export_photos(rendered.root, tmp_path / "photos")[0]
    with Image.open(path) as image:
        exif = image.getexif()
        assert exif[photo_io.MAKE] == photo_io.EXPORT_MAKE and exif[photo_io.MODEL] == photo_io.EXPORT_MODEL
        ifd = exif.get_ifd(photo_io.EXIF_IFD)
        assert set(ifd) == {photo_io.FOCAL_LENGTH, photo_io.FOCAL_PLANE_X_RESOLUTION, photo_io.FOCAL_PLANE_Y_RESOLUTION,
                            photo_io.FOCAL_PLANE_RESOLUTION_UNIT, photo_io.FOCAL_LENGTH_35MM}
        # The 35 mm equivalent agrees with the exact focal length, to EXIF's whole millimetre.
        focal_35mm = rendered.frames[0].camera.fl_x / 64 * 36
        assert abs(ifd[photo_io.FOCAL_LENGTH_35MM] - focal_35mm) <= 0.5


def test_natural_order(tmp_path):
    for name in ("img10.png", "img2.png", "IMG1.PNG", "img2b.jpg", "notes.txt", "._img3.jpg"):
        path = tmp_path / name
        if name.endswith(".txt") or name.startswith("."):
            path.write_text("not a photo")
        else:
            Image.new("RGB", (8, 6)).save(path)
    assert [photo.path.name for photo in read_photos(tmp_path)] == ["IMG1.PNG", "img2.png", "img2b.jpg", "img10.png"]


def _save_with_exif(path, size, ifd_tags=None, orientation=None):
    exif = Image.Exif()
    if orientation is not None:
        exif[photo_io.ORIENTATION] = orientation
    ifd = exif.get_ifd(photo_io.EXIF_IFD)
    ifd.update(ifd_tags or {})
    Image.new("RGB", size, (90, 120, 150)).save(path, exif=exif)


def test_focal_from_the_35mm_equivalent(tmp_path):
    _save_with_exif(tmp_path / "a.jpg", (400, 300), {photo_io.FOCAL_LENGTH_35MM: 50})
    assert read_photos(tmp_path)[0].focal_px == pytest.approx(50 / 36 * 400)


def test_focal_of_a_photo_scaled_after_it_was_taken(tmp_path):
    # 10 mm on a sensor of 100 px per mm, recorded at 800 px wide, stored at 400: 500 px.
    _save_with_exif(tmp_path / "a.jpg", (400, 300), {
        photo_io.FOCAL_LENGTH: 10.0, photo_io.FOCAL_PLANE_X_RESOLUTION: 100.0, photo_io.FOCAL_PLANE_RESOLUTION_UNIT: 4,
        photo_io.PIXEL_X_DIMENSION: 800})
    assert read_photos(tmp_path)[0].focal_px == pytest.approx(500.0)


def test_orientation_is_applied(tmp_path):
    _save_with_exif(tmp_path / "a.jpg", (40, 30), {photo_io.FOCAL_LENGTH_35MM: 36}, orientation=6)
    photo = read_photos(tmp_path)[0]
    assert (photo.width, photo.height) == (30, 40)
    assert photo.load().shape == (40, 30, 3)
    assert photo.focal_px == pytest.approx(40.0)


def test_no_exif_means_no_focal_length(tmp_path):
    Image.new("RGB", (8, 6)).save(tmp_path / "a.png")
    assert read_photos(tmp_path) == [Photo(path=tmp_path / "a.png", width=8, height=6, focal_px=None)]


def test_missing_folder(tmp_path):
    with pytest.raises(CoralmeterError, match="photo folder .*missing.* does not exist") as error:
        read_photos(tmp_path / "missing")
    assert "\n" not in str(error.value)


def test_folder_without_photos_names_the_extensions(tmp_path):
    (tmp_path / "notes.txt").write_text("no photos here")
    with pytest.raises(CoralmeterError, match=r"no photos in .*\.jpg, \.jpeg, \.png") as error:
        read_photos(tmp_path)
    assert "\n" not in str(error.value)


@pytest.mark.parametrize("content", [b"this is not a jpeg", b""])
def test_unreadable_photo_is_named(tmp_path, content):
    Image.new("RGB", (8, 6)).save(tmp_path / "good.png")
    (tmp_path / "broken.jpg").write_bytes(content)
    with pytest.raises(CoralmeterError, match="cannot read the photo .*broken.jpg") as error:
        read_photos(tmp_path)
    assert "\n" not in str(error.value)


def test_truncated_jpeg_is_named(tmp_path):
    Image.fromarray(np.random.default_rng(0).integers(0, 255, (64, 64, 3), dtype=np.uint8)).save(tmp_path / "cut.jpg")
    data = (tmp_path / "cut.jpg").read_bytes()
    (tmp_path / "cut.jpg").write_bytes(data[: len(data) // 2])
    with pytest.raises(CoralmeterError, match="cut.jpg"):
        read_photos(tmp_path)


def test_export_refuses_bad_requests(tmp_path, rendered):
    with pytest.raises(CoralmeterError, match="unknown photo format 'tiff': choose one of jpg, png"):
        export_photos(rendered.root, tmp_path / "out", image_format="tiff")
    with pytest.raises(CoralmeterError, match="quality must be 1-100"):
        export_photos(rendered.root, tmp_path / "out", quality=0)
    render_scene(lobed_blob(2), tmp_path / "geometry", RenderConfig(width=32, height=24, views=2, no_rgb=True), seed=0)
    with pytest.raises(CoralmeterError, match="without colour images: render it without --no-rgb"):
        export_photos(tmp_path / "geometry", tmp_path / "out")
    assert not (tmp_path / "out").exists()
