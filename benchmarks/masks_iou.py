"""How well ``coralmeter.reconstruct.masks.auto_masks`` cuts out colonies: IoU against true masks.

Each view of each rendered scene is composited, by its true mask, over backdrops: plain black,
white, grey and blue (with sensor noise and vignetting), and a textured sand-and-rock seabed
(a ground plane at the colony's base, rendered per view, with open water above the horizon).
Every backdrop's views go through ``auto_masks`` with the cameras and sparse "SfM" points
(sampled from the true depth maps and from a rough seabed, with noise): plain views should be
cut out by their backdrop, seabed views by GrabCut seeded from the points; a line says when not.

    python benchmarks/masks_iou.py /tmp/exp/branching /tmp/exp/tabular --views 10
"""

from __future__ import annotations

import argparse
import logging
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from coralmeter.io.scene import Camera, load_scene
from coralmeter.reconstruct.masks import auto_masks

PLAIN = {"black": (0, 0, 0), "white": (245, 245, 240), "grey": (128, 128, 128), "blue": (40, 90, 170)}
BACKDROPS = (*PLAIN, "seabed")


def plain_backdrop(image: np.ndarray, mask: np.ndarray, colour: tuple[int, int, int], rng: np.random.Generator) -> np.ndarray:
    """The colony over a backdrop of one colour, darkened towards the corners, with sensor noise.

    Shape:
        image: (H, W, 3) uint8; mask: (H, W) bool; returns: (H, W, 3) uint8.
    """
    height, width = mask.shape
    y, x = np.mgrid[0:height, 0:width]
    radius2 = ((x - width / 2) ** 2 + (y - height / 2) ** 2) / ((width / 2) ** 2 + (height / 2) ** 2)
    backdrop = np.asarray(colour, dtype=np.float32) * (1.0 - 0.15 * radius2)[..., None]
    out = np.where(mask[..., None], image.astype(np.float32), backdrop)
    return np.clip(out + rng.normal(0.0, 2.0, out.shape), 0, 255).astype(np.uint8)


def seabed_texture(rng: np.random.Generator, size: int = 1024) -> np.ndarray:
    """Sand, rock and algae patches under multi-scale brightness noise (value noise).

    Shape:
        returns: (size, size, 3) float32 RGB.
    """
    import cv2

    def noise(cells: int) -> np.ndarray:
        return cv2.resize(rng.uniform(-1, 1, (cells, cells)).astype(np.float32), (size, size),
                          interpolation=cv2.INTER_CUBIC)

    detail = sum(noise(cells) / octave for octave, cells in enumerate((8, 32, 128, 512), start=1))
    rock = np.clip(noise(12) * 3.0 + 0.3, 0, 1)[..., None]
    sand = np.array([196, 180, 140], dtype=np.float32)
    stone = np.array([105, 100, 92], dtype=np.float32)
    algae = np.array([90, 110, 60], dtype=np.float32)
    colour = sand * (1 - rock) + stone * rock
    colour = colour + (algae - colour) * np.clip(noise(24) * 2.0 - 0.8, 0, 1)[..., None]
    return np.clip(colour * (1.0 + 0.25 * detail[..., None]), 0, 255).astype(np.float32)


def seabed_view(camera: Camera, texture: np.ndarray, ground_z: float, extent: float) -> np.ndarray:
    """What the camera sees of the textured plane z = ground_z (texture over [-extent, extent]^2), water above.

    Shape:
        returns: (H, W, 3) float32.
    """
    import cv2

    origins, directions = camera.pixel_rays()
    with np.errstate(divide="ignore", invalid="ignore"):
        distance = (ground_z - origins[:, 2]) / directions[:, 2]
    ground = distance > 0
    hit = origins + directions * np.where(ground, distance, 0.0)[:, None]
    size = texture.shape[0]
    map_x = ((hit[:, 0] + extent) / (2 * extent) * size - 0.5).astype(np.float32).reshape(camera.height, camera.width)
    map_y = ((extent - hit[:, 1]) / (2 * extent) * size - 0.5).astype(np.float32).reshape(camera.height, camera.width)
    seen = cv2.remap(texture, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
    # Far seabed fades into the water colour, as it does under water.
    fade = np.clip(np.where(ground, distance, np.inf) / (4.0 * extent), 0, 1).reshape(camera.height, camera.width, 1)
    water = np.array([20, 70, 110], dtype=np.float32) + 40 * directions[:, 2].reshape(camera.height, camera.width, 1)
    return seen * (1 - fade) + water * fade


COLONY_POINTS = 4000
"""Sparse points made up on the colony (and as many on the seabed)."""


def sfm_points(frames, ground_z: float, extent: float, rng: np.random.Generator, colony: int = COLONY_POINTS,
               ground: int = 4000, noise: float = 0.003, roughness: float = 0.005) -> np.ndarray:
    """Sparse points as structure from motion gives them: on the colony (from true depth) and on a rough seabed.

    Shape:
        returns: (colony + ground, 3).
    """
    surface = np.concatenate([frame.camera.unproject(frame.load_depth()) for frame in frames])
    on_colony = surface[rng.choice(len(surface), min(colony, len(surface)), replace=False)]
    on_ground = np.c_[rng.uniform(-extent, extent, (ground, 2)), ground_z + rng.normal(0.0, roughness, ground)]
    points = np.concatenate([on_colony, on_ground])
    return points + rng.normal(0.0, noise, points.shape)


def iou(mask: np.ndarray, truth: np.ndarray) -> float:
    union = np.logical_or(mask, truth).sum()
    return float(np.logical_and(mask, truth).sum() / union) if union else 1.0


@dataclass
class Capture:
    """Views of a rendered scene with what compositing them needs.

    Attributes:
        images, truths, cameras: per view, the render on black, its true mask and its camera.
        ground_z: height of the seabed (the colony's lowest point).
        extent: half side of the seabed square, scene units.
        points: sparse "SfM" points, (N, 3): the colony's first, then the seabed's.
        texture: the seabed's texture, (S, S, 3) float32.
        colony_count: how many of ``points`` lie on the colony.
    """

    images: list[np.ndarray]
    truths: list[np.ndarray]
    cameras: list[Camera]
    ground_z: float
    extent: float
    points: np.ndarray
    texture: np.ndarray
    colony_count: int = 0

    def points_on(self, backdrop: str) -> np.ndarray:
        """The sparse points of a capture on ``backdrop``: a plain one gives structure from motion nothing to match."""
        return self.points[:self.colony_count] if backdrop in PLAIN else self.points


def capture(frames, rng: np.random.Generator) -> Capture:
    """Read the views of a rendered scene and make up its seabed and sparse points."""
    surface = np.concatenate([frame.camera.unproject(frame.load_depth()) for frame in frames])
    ground_z = float(surface[:, 2].min())
    extent = 3.0 * float(np.linalg.norm(surface - surface.mean(axis=0), axis=1).max())
    return Capture(images=[frame.load_image() for frame in frames], truths=[frame.load_mask() for frame in frames],
                   cameras=[frame.camera for frame in frames], ground_z=ground_z, extent=extent,
                   points=sfm_points(frames, ground_z, extent, rng), texture=seabed_texture(rng),
                   colony_count=min(COLONY_POINTS, len(surface)))


def composite(views: Capture, backdrop: str, rng: np.random.Generator) -> list[np.ndarray]:
    """Every view's colony over one of BACKDROPS."""
    if backdrop in PLAIN:
        return [plain_backdrop(image, truth, PLAIN[backdrop], rng) for image, truth in zip(views.images, views.truths)]
    photos = []
    for image, truth, camera in zip(views.images, views.truths, views.cameras):
        seabed = seabed_view(camera, views.texture, views.ground_z, views.extent)
        photo = np.where(truth[..., None], image, seabed) + rng.normal(0.0, 2.0, image.shape)
        photos.append(np.clip(photo, 0, 255).astype(np.uint8))
    return photos


def benchmark_scene(root: Path, views: int | None, seed: int) -> tuple[dict[str, list[float]], dict[str, dict[str, int]]]:
    """IoU per view for every backdrop, and how many views each method cut out."""
    rng = np.random.default_rng(seed)
    frames = load_scene(root).frames
    if views:
        frames = frames[:: max(1, len(frames) // views)][:views]
    scene = capture(frames, rng)
    scores, methods = {}, {}
    for backdrop in BACKDROPS:
        masks, report = auto_masks(composite(scene, backdrop, rng), scene.cameras, scene.points_on(backdrop))
        scores[backdrop] = [iou(mask, truth) for mask, truth in zip(masks, scene.truths)]
        methods[backdrop] = {method: report["method"].count(method) for method in set(report["method"])}
    return scores, methods


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("scenes", type=Path, nargs="+", help="rendered scene folders (images, masks, depth)")
    parser.add_argument("--views", type=int, default=None, help="views per scene (default: all)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--verbose", action="store_true", help="show the masks' log (methods, suspicious areas)")
    args = parser.parse_args()
    logging.basicConfig(level=logging.INFO if args.verbose else logging.ERROR, format="%(name)s: %(message)s")

    started = time.time()
    overall: dict[str, list[float]] = {backdrop: [] for backdrop in BACKDROPS}
    header = f"{'scene':<12}" + "".join(f"{backdrop:>15}" for backdrop in BACKDROPS)
    print("IoU against the true masks, mean / min over views")
    print(header)
    for root in args.scenes:
        scores, methods = benchmark_scene(root, args.views, args.seed)
        cells = "".join(f"{np.mean(scores[b]):>9.3f}/{np.min(scores[b]):.3f}" for b in BACKDROPS)
        print(f"{root.name:<12}{cells}")
        odd = {backdrop: counts for backdrop, counts in methods.items()
               if counts.get("backdrop" if backdrop == "seabed" else "grabcut", 0)}
        if odd:
            print(f"{'':<12}views cut out by the other method than expected: {odd}")
        for backdrop in BACKDROPS:
            overall[backdrop] += scores[backdrop]
    cells = "".join(f"{np.mean(overall[b]):>9.3f}/{np.min(overall[b]):.3f}" for b in BACKDROPS)
    print(f"{'overall':<12}{cells}")
    print(f"{sum(len(v) for v in overall.values())} masks in {time.time() - started:.0f} s")


if __name__ == "__main__":
    main()
