"""Colonies' photos spoilt as a real camera spoils them, for reading again (BENCHMARKS.md, "0.26.0").

    python benchmarks/photo_degrade.py /work/data/photo_eval2 /work/data/pd_water --variant water --per-form 3

Takes the first ``--per-form`` colonies (by id) of each growth form of a photo-rendered dataset
(``benchmarks/photo_eval.sh``'s: reef floor, marker, texture) and writes a dataset OUT whose
scenes hold the same cameras and the same colour images spoilt by ``--variant``:

    clean     the images as they are (the baseline, read by the same code)
    jpeg      JPEG at quality 50, then back (blocks and ringing at edges)
    noise     sensor noise: Gaussian, 6/255 per channel and pixel
    blur      defocus: Gaussian blur of 1.2 pixels
    water     seawater's colour: red kept at 45 %, green at 85 %, and a blue-green veil
              over a quarter of the light
    exposure  each photo's exposure drawn between ×0.6 and ×1.5, and its white balance by ±10 %
              a channel (a camera left on automatic)
    all       water, exposure, blur 0.8 px, noise 4/255 and JPEG 70 together

``--masks REC …`` instead compares the masks of reconstructed datasets (``reconstruct-dataset``'s
output of such a dataset) with the true masks of the renders they were photographed from, per
growth form: mean IoU, the holes inside the colony per photo (pieces of background that do
not reach the photo's border), which the silhouette descriptors read as thin parts, and the masks'
area against the true masks' (below 1: the masks fall short of the colony's edge).

``--texture DATASET …`` prints how many pixels the finest texture of each capture's photos spans
(``coralmeter.reconstruct.masks.capture_texture_scale``, the median over a capture's photos that
``reconstruct`` and ``predict`` take): median, 5th-95th percentile and largest over the captures, which is where
``AGREEMENT_BLURRED_SCALE`` and ``trust.TRAINED_TEXTURE_SCALE`` come from.

The meshes, masks and depth maps are linked, not copied (``reconstruct-dataset`` reads only the
images and the cameras' focal lengths). The draws are seeded by ``--seed`` and the colony's
id, so a rerun writes the same images; a colony already written is skipped, and each is
written under a temporary name, then renamed.
"""

from __future__ import annotations

import argparse
import hashlib
import io
import json
import os
import shutil
from collections import defaultdict
from pathlib import Path

import numpy as np
from PIL import Image
from scipy import ndimage

from coralmeter.io.dataset import Dataset

VARIANTS = ("clean", "jpeg", "noise", "blur", "water", "exposure", "all")
WATER_GAIN = np.array([0.45, 0.85, 1.0])
"""Seawater's attenuation of red, green and blue over a colony's distance."""
WATER_VEIL = np.array([0.05, 0.30, 0.38])
"""The veiling light's colour (backscatter), sRGB in [0, 1]."""
WATER_VEIL_SHARE = 0.25
"""Share of each pixel's light that is veil."""


def degrade(image: np.ndarray, variant: str, rng: np.random.Generator) -> np.ndarray:
    """One RGB uint8 photo spoilt by ``variant`` (see the module's doc)."""
    rgb = image[..., :3].astype(np.float64) / 255.0
    if variant == "clean":
        return image[..., :3].copy()
    if variant == "jpeg":
        return _jpeg(image[..., :3], 50)
    if variant == "noise":
        return _to_uint8(rgb + rng.normal(0.0, 6 / 255, rgb.shape))
    if variant == "blur":
        return _to_uint8(_blur(rgb, 1.2))
    if variant == "water":
        return _to_uint8(_water(rgb))
    if variant == "exposure":
        return _to_uint8(_exposure(rgb, rng))
    if variant == "all":
        spoilt = _blur(_exposure(_water(rgb), rng), 0.8)
        return _jpeg(_to_uint8(spoilt + rng.normal(0.0, 4 / 255, rgb.shape)), 70)
    raise SystemExit(f"unknown --variant {variant!r}: choose one of {', '.join(VARIANTS)}")


def _water(rgb: np.ndarray) -> np.ndarray:
    return rgb * WATER_GAIN * (1.0 - WATER_VEIL_SHARE) + WATER_VEIL * WATER_VEIL_SHARE


def _exposure(rgb: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    gain = np.exp(rng.uniform(np.log(0.6), np.log(1.5)))
    balance = rng.uniform(0.9, 1.1, 3)
    return rgb * gain * balance


def _blur(rgb: np.ndarray, sigma: float) -> np.ndarray:
    return ndimage.gaussian_filter(rgb, sigma=(sigma, sigma, 0.0), mode="nearest")


def _jpeg(image: np.ndarray, quality: int) -> np.ndarray:
    buffer = io.BytesIO()
    Image.fromarray(image).save(buffer, format="JPEG", quality=quality)
    buffer.seek(0)
    return np.asarray(Image.open(buffer).convert("RGB"))


def _to_uint8(rgb: np.ndarray) -> np.ndarray:
    return np.clip(np.round(rgb * 255.0), 0, 255).astype(np.uint8)


def _chosen(source: Dataset, per_form: int) -> list:
    kept, count = [], defaultdict(int)
    for record in sorted(source.records(), key=lambda r: r.id):
        if count[record.morphology] < per_form:
            count[record.morphology] += 1
            kept.append(record)
    return kept


def _seed(seed: int, coral_id: str) -> int:
    return int.from_bytes(hashlib.sha256(f"{seed}:{coral_id}".encode()).digest()[:8], "little")


def write_scene(source_scene: Path, scene: Path, variant: str, rng: np.random.Generator) -> None:
    """The scene folder ``scene``: ``source_scene``'s cameras and spoilt images, its masks and depth linked."""
    temporary = scene.with_name(scene.name + ".partial")
    shutil.rmtree(temporary, ignore_errors=True)
    (temporary / "images").mkdir(parents=True)
    transforms = json.loads((source_scene / "transforms.json").read_text())
    for frame in transforms["frames"]:
        image = np.asarray(Image.open(source_scene / frame["file_path"]).convert("RGB"))
        Image.fromarray(degrade(image, variant, rng)).save(temporary / frame["file_path"])
    for folder in ("masks", "depth"):
        if (source_scene / folder).is_dir():
            os.symlink((source_scene / folder).resolve(), temporary / folder)
    transforms.setdefault("coralmeter_degrade", {})["variant"] = variant
    (temporary / "transforms.json").write_text(json.dumps(transforms, indent=1))
    temporary.rename(scene)


def interior_holes(mask: np.ndarray) -> int:
    """Pieces of background (4-connected) inside a mask that do not reach the photo's border."""
    labels, count = ndimage.label(~mask)
    edge = np.unique(np.r_[labels[0], labels[-1], labels[:, 0], labels[:, -1]])
    return count - int(np.count_nonzero(edge))


def compare_masks(reconstructed: list[Path]) -> None:
    """Print mean mask IoU, interior holes per photo and the masks' area against the true masks' (the mean of
    their ratio), per growth form, of each reconstructed dataset."""
    print("| dataset | form | photos | mask IoU | holes a photo (true masks') | area / true area |")
    print("|---|---|---|---|---|---|")
    for root in reconstructed:
        dataset = Dataset(root).require()
        source = Dataset(json.loads((dataset.root / "dataset.json").read_text())["photos_of"]).require()
        by_form: dict[str, list[tuple[float, int, int, float]]] = defaultdict(list)
        for record in dataset.records():
            found = json.loads((dataset.scene_dir(record.id) / "transforms.json").read_text())
            truth = json.loads((source.scene_dir(record.id) / "transforms.json").read_text())
            true_masks = {Path(frame["file_path"]).stem: frame["mask_path"] for frame in truth["frames"]}
            for frame in found["frames"]:
                mask = np.asarray(Image.open(dataset.scene_dir(record.id) / frame["mask_path"])) > 0
                true = np.asarray(Image.open(source.scene_dir(record.id) / true_masks[Path(frame["file_path"]).stem])) > 0
                if true.shape != mask.shape:
                    true = np.asarray(Image.fromarray(true).resize(mask.shape[::-1], Image.NEAREST))
                union = np.count_nonzero(mask | true)
                by_form[record.morphology].append((np.count_nonzero(mask & true) / union if union else 1.0,
                                                   interior_holes(mask), interior_holes(true),
                                                   np.count_nonzero(mask) / max(np.count_nonzero(true), 1)))
        for form in sorted(by_form) + ["all"]:
            rows = np.array(by_form[form] if form != "all" else sum(by_form.values(), []))
            print(f"| {root.name} | {form} | {len(rows)} | {rows[:, 0].mean():.3f} | {rows[:, 1].mean():.1f} "
                  f"({rows[:, 2].mean():.1f}) | {rows[:, 3].mean():.3f} |")


def texture_scales(datasets: list[Path]) -> None:
    """Print the spread over each dataset's captures of their photos' median texture scale."""
    from coralmeter.io.scene import load_scene
    from coralmeter.reconstruct.masks import capture_texture_scale

    print("| dataset | captures | texture scale, pixels: median | 5-95 % | largest |")
    print("|---|---|---|---|---|")
    for root in datasets:
        dataset = Dataset(root).require()
        scales = []
        for record in dataset.records():
            scene = load_scene(dataset.scene_dir(record.id))
            scales.append(capture_texture_scale([frame.load_image() for frame in scene.frames]))
        low, median, high = np.percentile(scales, [5, 50, 95])
        print(f"| {root.name} | {len(scales)} | {median:.2f} | {low:.2f}-{high:.2f} | {max(scales):.2f} |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("source", type=Path, nargs="?", help="a dataset rendered with colour images (photo_eval.sh's)")
    parser.add_argument("out", type=Path, nargs="?")
    parser.add_argument("--variant", choices=VARIANTS)
    parser.add_argument("--per-form", type=int, default=3)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--masks", type=Path, nargs="+", metavar="REC", help="compare these reconstructed datasets' masks")
    parser.add_argument("--texture", type=Path, nargs="+", metavar="DATASET", help="print the photos' texture scale")
    args = parser.parse_args()
    if args.texture:
        texture_scales(args.texture)
        return
    if args.masks:
        compare_masks(args.masks)
        return
    if args.source is None or args.out is None or args.variant is None:
        parser.error("give SOURCE OUT --variant NAME (or --masks REC …, or --texture DATASET …)")
    source = Dataset(args.source).require()
    records = _chosen(source, args.per_form)
    out = Dataset(args.out)
    written = 0
    for record in records:
        folder = out.coral_dir(record.id)
        folder.mkdir(parents=True, exist_ok=True)
        if not out.mesh_path(record.id).exists():
            os.symlink(source.mesh_path(record.id).resolve(), out.mesh_path(record.id))
        scene = out.scene_dir(record.id)
        if (scene / "transforms.json").is_file():
            continue
        if not (source.scene_dir(record.id) / "transforms.json").is_file():
            raise SystemExit(f"{record.id} has no rendered scene in {source.root}: render it first")
        write_scene(source.scene_dir(record.id), scene, args.variant, np.random.default_rng(_seed(args.seed, record.id)))
        written += 1
    out.write_records(records)
    out.write_info({"degraded_from": str(source.root), "variant": args.variant, "per_form": args.per_form,
                    "seed": args.seed})
    print(f"{len(records)} colonies in {out.root} ({written} written now), photos {args.variant}")


if __name__ == "__main__":
    main()
