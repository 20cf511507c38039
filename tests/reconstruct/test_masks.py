"""Colony masks: plain backdrops, colony points vs the ground, GrabCut from projected points, auto_masks' report.

A toy branching colony is rendered on black; its true masks composite it over plain backdrops
and over a textured seabed (``benchmarks/masks_iou.py`` does the same on full-size scenes).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh

from coralmeter.errors import CoralmeterError, MissingExtraError
from coralmeter.io.scene import Camera, load_scene
from coralmeter.reconstruct import masks
from coralmeter.reconstruct.masks import auto_masks, backdrop_mask, colony_points, fill_pinholes, grabcut_mask
from coralmeter.render import RenderConfig, render_scene
from coralmeter.render.cameras import look_at

pytest.importorskip("cv2")
sys.path.insert(0, str(Path(__file__).parents[2] / "benchmarks"))
from masks_iou import PLAIN, capture, composite, iou  # noqa: E402


def _toy_colony() -> trimesh.Trimesh:
    """A trunk with five tilted branches: gaps between branches, thin parts, a foot on the ground."""
    parts = [trimesh.creation.capsule(height=0.6, radius=0.07)]
    for index in range(5):
        branch = trimesh.creation.capsule(height=0.45, radius=0.04)
        azimuth = 2 * np.pi * index / 5
        branch.apply_translation([0, 0, 0.225])
        branch.apply_transform(trimesh.transformations.rotation_matrix(0.7, [-np.sin(azimuth), np.cos(azimuth), 0]))
        branch.apply_translation([0, 0, 0.1 + 0.05 * index])
        parts.append(branch)
    mesh = trimesh.util.concatenate(parts)
    mesh.apply_translation(-mesh.bounds.mean(axis=0))
    mesh.apply_scale(1 / mesh.extents.max())
    mesh.visual.vertex_colors = np.tile([205, 195, 150, 255], (len(mesh.vertices), 1)).astype(np.uint8)
    return mesh


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    root = tmp_path_factory.mktemp("masks") / "toy"
    render_scene(_toy_colony(), root, RenderConfig(width=320, height=240, views=8), seed=3)
    return capture(load_scene(root).frames, np.random.default_rng(0))


@pytest.fixture(scope="module")
def seabed(scene):
    return composite(scene, "seabed", np.random.default_rng(1))


@pytest.mark.parametrize("colour", sorted(PLAIN))
def test_backdrop_mask_cuts_out_the_colony_on_plain_backdrops(scene, colour):
    photos = composite(scene, colour, np.random.default_rng(2))
    for photo, truth in zip(photos, scene.truths):
        result = backdrop_mask(photo)
        assert result is not None
        mask, info = result
        assert mask.shape == truth.shape and mask.dtype == bool
        assert iou(mask, truth) >= 0.95
        assert np.allclose(info["backdrop_rgb"], PLAIN[colour], atol=25)


def test_backdrop_mask_keeps_a_colony_cut_by_the_frame(scene):
    photo, truth = composite(scene, "blue", np.random.default_rng(3))[0], scene.truths[0]
    rows = np.nonzero(truth.any(axis=1))[0]
    cut = slice(0, (rows[0] + rows[-1]) // 2)  # the frame's bottom edge crosses the colony
    mask, info = backdrop_mask(photo[cut])
    assert iou(mask, truth[cut]) >= 0.95
    assert info["border_on_backdrop"] < 1.0


def test_backdrop_mask_of_an_empty_backdrop_is_empty():
    photo = np.clip(np.random.default_rng(4).normal(60, 2, (120, 160, 3)), 0, 255).astype(np.uint8)
    mask, _ = backdrop_mask(photo)
    assert not mask.any()


def test_backdrop_mask_refuses_a_natural_background(seabed):
    assert all(backdrop_mask(photo) is None for photo in seabed)


def test_backdrop_mask_reads_grey_photos(scene):
    grey = composite(scene, "black", np.random.default_rng(5))[1].mean(axis=2).astype(np.uint8)
    mask, _ = backdrop_mask(grey)
    assert iou(mask, scene.truths[1]) >= 0.95


@pytest.mark.parametrize("photo", [np.zeros((10, 10, 3), dtype=np.float32), np.zeros((10, 10, 2), dtype=np.uint8),
                                   np.zeros(10, dtype=np.uint8)])
def test_masks_refuse_what_is_not_a_photo(photo):
    with pytest.raises(CoralmeterError, match="not an 8-bit RGB image"):
        backdrop_mask(photo)


def _is_colony(scene, points: np.ndarray) -> np.ndarray:
    """Ground truth for the benchmark's points: the colony's lie off the seabed's rough plane."""
    return points[:, 2] > scene.ground_z + 0.03


def test_colony_points_split_colony_from_ground(scene):
    truth = _is_colony(scene, scene.points)
    found = colony_points(scene.points, scene.cameras)
    assert found.shape == truth.shape and found.dtype == bool
    assert (found & truth).sum() / truth.sum() >= 0.95
    assert (found & ~truth).sum() <= 0.01 * found.sum()


def test_colony_points_leave_out_things_far_from_the_colony(scene):
    rock = np.random.default_rng(6).normal([2.0, 0.0, scene.ground_z + 0.3], 0.1, (300, 3))
    found = colony_points(np.concatenate([scene.points, rock]), scene.cameras)
    assert not found[-len(rock):].any()


def test_colony_points_without_ground_keep_the_colony(scene):
    colony = scene.points[_is_colony(scene, scene.points)]
    assert colony_points(colony, scene.cameras).mean() >= 0.95


def _ring(count: int = 8, distance: float = 2.5, elevation_deg: float = 35.0) -> list[Camera]:
    cameras = []
    for index in range(count):
        azimuth = 2 * np.pi * index / count
        eye = distance * np.array([np.cos(azimuth) * np.cos(np.radians(elevation_deg)),
                                   np.sin(azimuth) * np.cos(np.radians(elevation_deg)), np.sin(np.radians(elevation_deg))])
        cameras.append(Camera(320, 240, 300.0, 300.0, 160.0, 120.0, look_at(eye, np.zeros(3))))
    return cameras


def test_colony_points_do_not_take_a_tabular_top_for_the_ground():
    rng = np.random.default_rng(7)
    radius, angle = np.sqrt(rng.uniform(0, 0.25, 3000)), rng.uniform(0, 2 * np.pi, 3000)
    plate = np.c_[radius * np.cos(angle), radius * np.sin(angle), np.full(3000, 0.2)]
    stalk = np.c_[rng.normal(0, 0.03, (400, 2)), rng.uniform(-0.3, 0.2, 400)]
    ground = np.c_[rng.uniform(-2, 2, (1500, 2)), np.full(1500, -0.3)]
    points = np.concatenate([plate, stalk, ground]) + rng.normal(0, 0.002, (4900, 3))
    found = colony_points(points, _ring())
    assert found[:3000].mean() >= 0.99
    assert not found[-1500:].any()


@pytest.mark.parametrize("seen", [600, 100])
def test_colony_points_find_the_ground_past_a_tabular_top_that_fills_the_frame(seen):
    # A close-up: the plate holds most of the points, the ground only patches past its rim, far
    # out (16 % of the points, and 3 %: fewer than the ground's least share of them all).
    rng = np.random.default_rng(7)
    radius, angle = np.sqrt(rng.uniform(0, 0.25, 3000)), rng.uniform(0, 2 * np.pi, 3000)
    plate = np.c_[radius * np.cos(angle), radius * np.sin(angle), np.full(3000, 0.2)]
    stalk = np.c_[rng.normal(0, 0.03, (100, 2)), rng.uniform(-0.3, 0.2, 100)]
    radius, angle = rng.uniform(0.6, 3.0, seen), rng.uniform(0, 2 * np.pi, seen)
    ground = np.c_[radius * np.cos(angle), radius * np.sin(angle), np.full(seen, -0.3)]
    points = np.concatenate([plate, stalk, ground]) + rng.normal(0, 0.002, (3100 + seen, 3))
    found = colony_points(points, _ring(distance=1.6))
    assert found[:3000].mean() >= 0.99
    assert not found[-seen:].any()


def test_stray_points_below_the_ground_leave_it_the_ground():
    rng = np.random.default_rng(8)
    ground = np.c_[rng.uniform(-2, 2, (1500, 2)), np.full(1500, -0.3)] + rng.normal(0, 0.002, (1500, 3))
    stray = rng.normal([0.0, 0.0, -1.0], 0.1, (60, 3))  # some ten of them lie on any slab as thick as the ground
    normal, offset, _ = masks.ground_plane(np.concatenate([ground, stray]), _ring())
    assert normal[2] > 0.999 and offset == pytest.approx(-0.3, abs=0.01)


def test_colony_points_need_cameras_that_converge(scene):
    with pytest.raises(CoralmeterError, match="no cameras"):
        colony_points(scene.points, [])
    with pytest.raises(CoralmeterError, match="parallel"):
        colony_points(scene.points, scene.cameras[:1])


def test_grabcut_mask_grows_the_colony_from_projected_points(scene, seabed):
    colony = _is_colony(scene, scene.points)
    for photo, truth, camera in zip(seabed, scene.truths, scene.cameras):
        foreground = masks._visible(camera, scene.points[colony])
        background = masks._visible(camera, scene.points[~colony])
        mask = grabcut_mask(photo, foreground, background)
        assert mask.shape == truth.shape
        assert iou(mask, truth) >= 0.85


def test_grabcut_mask_defaults_to_the_border_as_background(scene, seabed):
    foreground = masks._visible(scene.cameras[0], scene.points[_is_colony(scene, scene.points)])
    assert iou(grabcut_mask(seabed[0], foreground), scene.truths[0]) >= 0.85


def test_masks_leave_out_what_is_known_not_to_be_colony(scene, seabed):
    """A scale marker's card (given as pixels to exclude) never joins the mask, even with colony seeds on it."""
    truth, camera = scene.truths[0], scene.cameras[0]
    foreground = masks._visible(camera, scene.points[_is_colony(scene, scene.points)])
    rows, columns = np.nonzero(truth)
    card = np.zeros_like(truth)
    card[rows.min():rows.min() + (rows.max() - rows.min()) // 3, :] = True  # the colony's top third
    cut = grabcut_mask(seabed[0], foreground, exclude=card)
    assert not (cut & card).any()
    assert iou(cut, truth & ~card) >= 0.85
    plain = composite(scene, "grey", np.random.default_rng(8))
    found, _ = auto_masks([plain[0], seabed[1]], scene.cameras[:2], scene.points, exclude=[card, None])
    assert not (found[0] & card).any() and iou(found[0], truth & ~card) >= 0.95
    assert iou(found[1], scene.truths[1]) >= 0.85


def test_colour_veto_reopens_background_coloured_probable_colony():
    """Probable colony coloured like the sure background all about it (water in a fan's gaps) becomes probable
    background; probable colony coloured like the sure colony stays, and sure labels are untouched."""
    import cv2

    rng = np.random.default_rng(0)
    pink, teal = np.array([200, 120, 150]), np.array([60, 130, 140])
    rgb = np.empty((60, 80, 3))
    rgb[:, :40], rgb[:, 40:] = pink, teal
    rgb = np.clip(rgb + rng.normal(0, 8, rgb.shape), 0, 255).astype(np.uint8)
    labels = np.full((60, 80), cv2.GC_PR_FGD, np.uint8)
    labels[:10, :40] = cv2.GC_FGD  # sure colony: pink
    labels[50:, 40:] = cv2.GC_BGD  # sure background: teal
    before = labels.copy()
    masks._veto_background_coloured(cv2, rgb, labels)
    probable = before == cv2.GC_PR_FGD
    assert (labels[:, :40][probable[:, :40]] == cv2.GC_PR_FGD).all()
    # a window's width off the pink, every teal pixel is vetoed
    assert (labels[:, 40 + masks.VETO_WINDOW:][probable[:, 40 + masks.VETO_WINDOW:]] == cv2.GC_PR_BGD).all()
    assert (labels[~probable] == before[~probable]).all()


def test_grabcut_mask_without_seeds_is_empty(seabed):
    assert not grabcut_mask(seabed[0], np.array([[-5.0, 3.0], [1e6, 1e6]])).any()


def test_auto_masks_picks_the_method_per_photo_and_reports(scene, seabed):
    plain = composite(scene, "grey", np.random.default_rng(8))
    photos = [plain[0], seabed[1], plain[2], seabed[3]]
    found, report = auto_masks(photos, scene.cameras[:4], scene.points_on("grey"))
    assert report["method"] == ["backdrop", "grabcut", "backdrop", "grabcut"]
    assert [round(area, 6) for area in report["area_fraction"]] == [round(float(m.mean()), 6) for m in found]
    assert report["colony_points"] > 0 and report["suspicious"] == [] and report["backdrop_rejected"] == []
    assert report["ground_agreement_photos"] == 0  # eight views are too far apart to compare
    scores = [iou(mask, truth) for mask, truth in zip(found, scene.truths)]
    # the seabed's photos have no points on the seabed to seed its background (only the border)
    assert min(scores[0], scores[2]) >= 0.85 and min(scores[1], scores[3]) >= 0.8


def _disk(radius: int, size: int = 128) -> np.ndarray:
    v, u = np.mgrid[:size, :size]
    return (u - size / 2 + 0.5) ** 2 + (v - size / 2 + 0.5) ** 2 <= radius**2


def test_fill_pinholes_closes_pinholes_and_keeps_gaps_and_the_border():
    disk = _disk(40)
    holed = disk.copy()
    for v, u in np.random.default_rng(0).integers(34, 94, (8, 2)):  # one-pixel holes, 0.02 % of the mask each
        holed[v, u] = False
    filled, count = fill_pinholes(holed)
    np.testing.assert_array_equal(filled, disk)
    assert count == (disk & ~holed).sum()
    gap = disk.copy()
    gap[54:74, 54:74] = False  # a fan's gap: 400 pixels, 8 % of the mask
    np.testing.assert_array_equal(fill_pinholes(gap)[0], gap)
    cut = disk.copy()
    cut[:, :70] = False  # background that reaches the image's border is no hole
    cut[60, 80] = False
    assert fill_pinholes(cut)[0][60, 80] and not fill_pinholes(cut)[0][60, 10]
    assert fill_pinholes(np.zeros((8, 8), dtype=bool))[1] == 0


def test_auto_masks_have_no_pinholes(monkeypatch):
    holed = _disk(40)
    holed[50, 60] = holed[70, 66] = False  # what a finely textured colony leaves in GrabCut's or the backdrop's mask
    monkeypatch.setattr(masks, "backdrop_mask", lambda image: (holed.copy(), {}))
    photos = [np.zeros((128, 128, 3), dtype=np.uint8)] * 2
    found, report = auto_masks(photos)
    assert all(mask[50, 60] and mask[70, 66] for mask in found)
    assert report["pinholes_filled"] == 4
    card = np.zeros((128, 128), dtype=bool)
    card[48:53, 58:63] = True  # a marker's card is never colony, filled or not
    found, _ = auto_masks(photos, exclude=[card, None])
    assert not found[0][50, 60] and found[1][50, 60]


def test_auto_masks_flag_suspicious_masks(scene):
    plain = composite(scene, "black", np.random.default_rng(9))
    photos = [*plain[:4], np.zeros_like(plain[0])]
    _, report = auto_masks(photos)
    assert report["method"] == ["backdrop"] * 5 and "colony_points" not in report
    assert [(entry["photo"], entry["reason"]) for entry in report["suspicious"]] == [(4, "empty")]


def test_auto_masks_reject_a_backdrop_mask_the_points_contradict(scene):
    """A second object on the backdrop, away from the colony, is no colony: GrabCut cuts it away."""
    photos = composite(scene, "black", np.random.default_rng(10))
    photo, truth = photos[0], scene.truths[0]
    columns = np.nonzero(truth.any(axis=0))[0]
    left = columns[0] > truth.shape[1] - columns[-1]
    box = (slice(40, 200), slice(5, columns[0] - 10) if left else slice(columns[-1] + 10, truth.shape[1] - 5))
    photo[box] = (170, 150, 120)
    assert iou(backdrop_mask(photo)[0], truth) < 0.7
    found, report = auto_masks(photos, scene.cameras, scene.points_on("black"))
    assert report["method"] == ["grabcut"] + ["backdrop"] * (len(photos) - 1)
    assert [entry["photo"] for entry in report["backdrop_rejected"]] == [0]
    assert iou(found[0], truth) >= 0.85


def test_auto_masks_reject_a_backdrop_with_a_floors_points_on_it(scene):
    """Sparse points on the backdrop away from the colony say it is a floor, however plain its colour: a floor under
    sensor noise passes the colour test, and its mask takes in the floor round the colony."""
    photos = composite(scene, "grey", np.random.default_rng(11))
    _, plain = auto_masks(photos, scene.cameras, scene.points_on("grey"))
    assert plain["method"] == ["backdrop"] * len(photos) and plain["backdrop_rejected"] == []
    found, report = auto_masks(photos, scene.cameras, scene.points)  # the seabed's points too
    assert report["method"] == ["grabcut"] * len(photos)
    assert all("sparse points of a textured floor" in entry["reason"] for entry in report["backdrop_rejected"])
    # points off the colony at its foot or behind it are not a floor
    near = scene.points[scene.colony_count:]
    near = near[np.linalg.norm(near[:, :2] - scene.points[:scene.colony_count, :2].mean(axis=0), axis=1) < 0.3]
    _, close = auto_masks(photos, scene.cameras, np.concatenate([scene.points_on("grey"), near]))
    assert close["method"] == ["backdrop"] * len(photos)


def test_auto_masks_need_points_for_a_natural_background(scene, seabed):
    with pytest.raises(CoralmeterError, match="photo 0 has no plain backdrop") as info:
        auto_masks(seabed[:2], scene.cameras[:2])
    assert "\n" not in str(info.value)
    with pytest.raises(CoralmeterError, match="one camera per photo"):
        auto_masks(seabed[:2], scene.cameras[:1], scene.points)


def test_auto_masks_need_points_on_the_colony(scene, seabed):
    ground = scene.points[scene.points[:, 2] < scene.ground_z + 0.015]
    with pytest.raises(CoralmeterError, match="lies on the colony"):
        auto_masks(seabed, scene.cameras, ground)


def test_masks_without_opencv_name_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "cv2", None)
    with pytest.raises(MissingExtraError, match="opencv-python-headless.*photos"):
        backdrop_mask(np.zeros((8, 8, 3), dtype=np.uint8))


@pytest.fixture(scope="module")
def reef(tmp_path_factory):
    """The toy colony with surface detail, rendered on the reef floor (sand ripples, water) in a ring of 24:
    colony and ground alike are pale and textured, and near neighbours see the same ground."""
    root = tmp_path_factory.mktemp("masks") / "reef"
    config = RenderConfig(width=320, height=240, views=24, texture=1.0, background="reef", light_intensity=0.1)
    render_scene(_toy_colony(), root, config, seed=3)
    return capture(load_scene(root).frames, np.random.default_rng(0))


TOY_TOP = 1.2
"""Above the toy colony's top (it is 1 tall, standing on the ground)."""


def _ground(views) -> tuple[np.ndarray, float, float]:
    return np.array([0.0, 0.0, 1.0]), views.ground_z, 0.01


def test_ground_agreement_tells_the_ground_from_what_stands_on_it(reef):
    import cv2

    found = masks.ground_agreement(reef.images, reef.cameras, _ground(reef), TOY_TOP)
    assert len(found) == len(reef.images)
    found_ground, stands_out = [], []
    for (on_ground, raised), truth, photo in zip(found, reef.truths, reef.images):
        assert on_ground.shape == raised.shape == truth.shape
        assert not (on_ground & raised).any()
        assert (on_ground & truth).sum() <= 0.02 * on_ground.sum()  # ground is colony only at its very foot
        _, spread = masks._window_stats(cv2, cv2.cvtColor(photo, cv2.COLOR_RGB2GRAY).astype(np.float32))
        found_ground.append(on_ground[(spread > 8) & ~truth].mean())
        stands_out.append(raised[truth].mean())
        near = cv2.dilate(truth.astype(np.uint8), np.ones((9, 9), np.uint8)) > 0
        assert (raised & ~near).sum() <= 0.1 * raised.sum()  # little but the colony stands out...
    assert np.mean(stands_out) >= 0.08  # ...and it does
    assert np.mean(found_ground) >= 0.25  # textured ground is found (not all: shaded ripples change with the light)


def test_ground_agreement_on_blurred_photos_keeps_the_colony_off_the_ground(reef):
    """Blur (defocus, motion) makes small windows of colony correlate with the warped ground by chance: the
    photos are compared at a size at which they are sharp again, so the colony is rarely taken for ground."""
    import cv2

    blurred = [cv2.GaussianBlur(photo, (0, 0), 1.5) for photo in reef.images]
    found = masks.ground_agreement(blurred, reef.cameras, _ground(reef), TOY_TOP)
    on_colony = np.mean([(on_ground & truth).sum() / truth.sum() for (on_ground, _), truth in zip(found, reef.truths)])
    ground = np.mean([on_ground[~truth].mean() for (on_ground, _), truth in zip(found, reef.truths)])
    assert on_colony <= 0.035  # compared as they are: 0.047
    assert ground >= 0.04  # compared as they are: 0.014
    assert np.mean([raised[truth].mean() for (_, raised), truth in zip(found, reef.truths)]) >= 0.08


def test_texture_scale_grows_with_blur():
    import cv2

    texture = cv2.GaussianBlur(np.random.default_rng(5).normal(128, 40, (240, 320)).astype(np.float32), (0, 0), 0.6)
    scales = [masks.texture_scale(cv2, cv2.GaussianBlur(texture, (0, 0), sigma) if sigma else texture)
              for sigma in (0, 1.0, 1.5)]
    assert scales[0] < masks.AGREEMENT_BLURRED_SCALE < scales[1] < scales[2]
    assert masks.texture_scale(cv2, np.full((40, 50), 90, np.float32)) == 0.0


@pytest.mark.parametrize("eye_height", [1.5, -0.5])  # a camera above the ground, and one below it
def test_ground_homography_maps_a_pixel_where_its_ground_point_projects(eye_height):
    """The plane's homography, its hit test and its depth row agree with casting each ray onto the ground
    (z = 0.25) and projecting the point into a neighbour; the cameras look level, so half the rays miss, and the neighbour faces the other way."""
    from coralmeter.render.cameras import look_at

    normal, offset = np.array([0.0, 0.0, 1.0]), 0.25
    camera, other = (Camera(width=64, height=48, fl_x=40.0, fl_y=41.0, cx=31.0, cy=25.0,
                            camera_to_world=look_at(np.array([3.0 * np.cos(a), 3.0 * np.sin(a), eye_height]),
                                                    np.array([0.0, 0.0, eye_height])))
                     for a in (0.0, 2.5))
    origins, directions = camera.pixel_rays()
    reach = (offset - origins @ normal) / (directions @ normal)
    hits = reach > 0
    uv, depth = other.project(origins[hits] + reach[hits, None] * directions[hits])
    rays = masks._pixel_to_ray(camera)
    height_below = offset - float(camera.position @ normal)
    rows, columns = np.divmod(np.arange(camera.width * camera.height), camera.width)
    pixels = np.c_[columns + 0.5, rows + 0.5, np.ones(len(rows))]
    assert np.array_equal((pixels @ (normal @ rays)) * height_below > 0, hits)
    assert 0.3 < hits.mean() < 0.7
    mapped = pixels[hits] @ masks._ground_homography(camera, other, rays, normal, height_below).T
    assert np.allclose(mapped[:, :2] / mapped[:, 2:], uv, atol=1e-6)
    assert np.array_equal(mapped[:, 2] * np.sign(height_below) > 0, depth > 0)
    assert (depth > 0).any() and (depth <= 0).any()  # the neighbour sees some of those ground points, not all


def test_ground_agreement_needs_near_neighbours(reef):
    """Cameras 60 degrees apart see different ground hidden behind the colony: nothing is decided."""
    found = masks.ground_agreement(reef.images[::4], reef.cameras[::4], _ground(reef), TOY_TOP)
    assert not any(on_ground.any() or raised.any() for on_ground, raised in found)


def test_through_cylinder_follows_the_geometry():
    origins = np.array([[5.0, 0, 1], [5.0, 0, 1], [5.0, 0, 1], [5.0, 0, 3], [0.5, 0, 0.5]])
    directions = np.array([[-1.0, 0, 0], [-1.0, 0, 0.5], [0, 1.0, 0], [-1.0, 0, 0], [0, 0, 1.0]])
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    inside = masks._through_cylinder(origins, directions, np.array([0.0, 0, 1]), 0.0, np.zeros(3), 1.0, 2.0)
    # level at height 1 through the axis; rising above the top before the axis; parallel, 5 away;
    # level above the top; straight up inside the cylinder
    assert inside.tolist() == [True, False, False, False, True]


def test_auto_masks_on_a_reef_floor_gain_from_the_ground_agreement(reef):
    """Pale coral on pale sand: colour alone confuses them; the ground plane's agreement does not."""
    found, report = auto_masks(reef.images, reef.cameras, reef.points)
    assert set(report["method"]) == {"grabcut"} and report["ground_agreement_photos"] == len(reef.images)
    seeds = masks._Seeds(reef.points, reef.cameras)
    colour_only = [grabcut_mask(photo, *seeds.project(camera)) for photo, camera in zip(reef.images, reef.cameras)]
    with_agreement = [iou(mask, truth) for mask, truth in zip(found, reef.truths)]
    without = [iou(mask, truth) for mask, truth in zip(colour_only, reef.truths)]
    assert np.mean(with_agreement) >= np.mean(without) + 0.01
    assert min(with_agreement) >= 0.88
