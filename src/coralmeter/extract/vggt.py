"""The ``vggt`` extractor: the paper's point maps from VGGT's point-map branch (optional extra).

Needs ``pip install "coralmeter[vggt]"`` (VGGT installs from its Git repository) and the
VGGT-1B weights, from a local path or the Hugging Face cache; nothing is downloaded. The
filters are those of VGGT's demo (``predictions_to_glb``): a confidence percentile over all
pixels, the black-background filter (RGB sum < 16 of 255), and the scene's masks when given.
VGGT's points live in its own frame (the first camera's, OpenCV axes, arbitrary scale), so
the cloud's robust centre and scale are what make it comparable across corals.
"""

from __future__ import annotations

import functools
import logging
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from PIL import Image

from coralmeter.errors import CoralmeterError, MissingExtraError
from coralmeter.extract.base import ExtractOptions, PointCloud, finish_cloud
from coralmeter.extract.depth import _pick_frames
from coralmeter.io.scene import Frame, load_scene

if TYPE_CHECKING:
    import torch

logger = logging.getLogger(__name__)

TARGET_WIDTH = 518
"""VGGT's input width (``load_and_preprocess_images``, mode "crop")."""
PATCH = 14
"""VGGT's patch size: the input height is rounded to a multiple of it."""


@dataclass
class VGGTOptions(ExtractOptions):
    """Settings of the ``vggt`` extractor."""

    weights: str | None = None
    """Local weights: a ``model.pt`` state dict or a folder saved by ``save_pretrained``;
    None = ``repo_id`` from the Hugging Face cache (offline)."""
    repo_id: str = "facebook/VGGT-1B"
    """Hugging Face model id looked up in the local cache when ``weights`` is None."""
    device: str = "auto"
    """"auto" (CUDA when available), "cpu", "cuda" or "cuda:N"."""
    chunk_size: int = 0
    """Frames per forward pass (0 = all at once). Each chunk also holds the first frame,
    and is aligned to the first chunk by a similarity fit of that frame's point maps."""
    max_views: int = 0
    """Use at most this many views, evenly spaced through the scene's frames (0 = all)."""
    conf_percentile: float = 50.0
    """Drop points below this percentile of ``world_points_conf`` over all pixels (VGGT
    demo's default); 0 keeps all."""
    mask_black_bg: bool = True
    """Drop pixels whose RGB sum is below 16 (of 255): the black background of masked renders."""
    use_masks: bool = True
    """Keep only pixels inside the scene's masks (resized to the model's resolution) when given."""
    align_to_scene: bool = False
    """Map the cloud into scene coordinates by a similarity fit of VGGT's camera centres to
    the scene's (needs posed cameras); off = VGGT's own frame, as in the paper."""


def extract_vggt(scene_dir: str | Path, options: VGGTOptions | None = None, model: Any = None) -> PointCloud:
    """VGGT point maps of a scene's images, filtered as VGGT's demo does, merged into a cloud.

    Args:
        scene_dir: a scene folder with RGB images (masks optional).
        options: settings; defaults when None.
        model: a VGGT-like module (``model(images)`` with images (S, 3, H, W) in [0, 1]
            returning VGGT's output dict); None loads VGGT from ``options``.

    Returns:
        the cloud, confidence = ``world_points_conf`` (>= 1); ``meta["frame"]`` says whose
        coordinates the points are in.

    Raises:
        MissingExtraError: when ``vggt`` is not installed and no model is given.
        CoralmeterError: for missing weights, images or masks of the wrong kind.
    """
    import torch

    options = options or VGGTOptions()
    options.validate()
    started = time.perf_counter()
    scene = load_scene(scene_dir)
    frames = _pick_frames(scene.frames, options.max_views)
    device = _device(options.device)
    if model is None:
        model = load_vggt(options.weights, options.repo_id, str(device))
    images = torch.from_numpy(np.stack([preprocess_image(_image(frame, i)) for i, frame in enumerate(frames)]))
    masks = _masks(frames, images.shape[-2:]) if options.use_masks else None
    points, confidence, pose_enc = _run_chunks(model, images, device, options.chunk_size, masks)
    keep = filter_points(confidence, images.numpy(), masks, options.conf_percentile, options.mask_black_bg)
    meta: dict[str, Any] = {
        "extractor": "vggt", "settings": asdict(options), "views_used": len(frames),
        "model_resolution": [int(images.shape[-1]), int(images.shape[-2])], "masks_used": masks is not None,
        "frame": "vggt_first_camera (OpenCV axes, VGGT's scale)",
    }
    cloud_points = points[keep]
    cameras = _cameras(pose_enc, images.shape[-2:])
    if cameras is not None:
        meta["vggt_extrinsic"], meta["vggt_intrinsic"] = cameras
    if options.align_to_scene:
        if cameras is None:
            raise CoralmeterError('align_to_scene needs VGGT\'s cameras: install vggt (pip install "coralmeter[vggt]") and use chunk_size=0')
        extrinsic = np.asarray(cameras[0])
        centres = -np.einsum("sji,sj->si", extrinsic[:, :, :3], extrinsic[:, :, 3])
        scale, rotation, translation = similarity_fit(centres, np.array([frame.camera.position for frame in frames]))
        cloud_points = scale * cloud_points @ rotation.T + translation
        meta["frame"] = "scene (similarity fit of VGGT's camera centres)"
        meta["alignment_scale"] = scale
    cloud = finish_cloud(cloud_points, confidence.reshape(-1)[keep], options, meta)
    cloud.meta["seconds"] = time.perf_counter() - started
    logger.info("vggt: %d points from %d views in %.2f s", len(cloud), len(frames), cloud.meta["seconds"])
    return cloud


@functools.lru_cache(maxsize=2)
def load_vggt(weights: str | None, repo_id: str, device: str) -> torch.nn.Module:
    """VGGT in eval mode on ``device``, from local weights or the Hugging Face cache (offline).

    Raises:
        MissingExtraError: when ``vggt`` is not installed.
        CoralmeterError: when the weights are not found locally.
    """
    import torch

    try:
        from vggt.models.vggt import VGGT
    except ImportError as error:
        raise MissingExtraError("vggt", "vggt", "the vggt extractor") from error
    if weights:
        path = Path(weights)
        if not path.exists():
            raise CoralmeterError(f"VGGT weights {path} do not exist: pass weights= a model.pt or a save_pretrained folder")
        if path.is_dir():
            model = VGGT.from_pretrained(str(path))
        else:
            model = VGGT()
            state = torch.load(path, map_location="cpu", weights_only=True)
            model.load_state_dict(state.get("model", state) if isinstance(state, dict) else state)
    else:
        try:
            model = VGGT.from_pretrained(repo_id, local_files_only=True)
        except (OSError, ValueError) as error:
            raise CoralmeterError(
                f"VGGT weights {repo_id} are not in the Hugging Face cache and nothing is downloaded: "
                f"pass weights=PATH to a model.pt, or fetch them once with 'huggingface-cli download {repo_id}'"
            ) from error
    return model.eval().to(device)


def preprocess_image(image: np.ndarray) -> np.ndarray:
    """An RGB image as ``vggt.utils.load_fn.load_and_preprocess_images`` (mode "crop") makes it.

    Width 518, height scaled alike and rounded to a multiple of 14 (bicubic), centre-cropped
    to 518 when taller; values in [0, 1].

    Shape:
        image: (H, W, 3) uint8; returns (3, H', W') float32.
    """
    width, height = _model_size(image.shape[1], image.shape[0])
    resized = np.asarray(Image.fromarray(image).resize((width, height), Image.Resampling.BICUBIC), dtype=np.float32) / 255.0
    return _crop(resized).transpose(2, 0, 1).copy()


def preprocess_mask(mask: np.ndarray) -> np.ndarray:
    """A mask resized (nearest) and cropped like :func:`preprocess_image`.

    Shape:
        mask: (H, W) bool; returns (H', W') bool.
    """
    width, height = _model_size(mask.shape[1], mask.shape[0])
    resized = np.asarray(Image.fromarray(mask.astype(np.uint8) * 255).resize((width, height), Image.Resampling.NEAREST)) >= 128
    return _crop(resized)


def filter_points(confidence: np.ndarray, images: np.ndarray, masks: np.ndarray | None,
                  conf_percentile: float, mask_black_bg: bool) -> np.ndarray:
    """VGGT demo's filters: confidence percentile (over all pixels), black background, masks.

    Shape:
        confidence: (S, H, W); images: (S, 3, H, W) in [0, 1]; masks: (S, H, W) bool or None;
        returns (S*H*W,) bool over the flattened pixels.
    """
    conf = confidence.reshape(-1)
    threshold = np.percentile(conf, conf_percentile) if conf_percentile > 0 else 0.0
    keep = (conf >= threshold) & (conf > 1e-5)
    if mask_black_bg:
        colours = (images.transpose(0, 2, 3, 1).reshape(-1, 3) * 255).astype(np.uint8)
        keep &= colours.sum(axis=1, dtype=np.int64) >= 16
    if masks is not None:
        keep &= masks.reshape(-1)
    return keep


def similarity_fit(source: np.ndarray, target: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """Umeyama's least-squares similarity: ``target ≈ scale * rotation @ source + translation``.

    Shape:
        source, target: (N, 3), N >= 3 not collinear; returns scale, (3, 3), (3,).
    """
    source_mean, target_mean = source.mean(axis=0), target.mean(axis=0)
    centred_source, centred_target = source - source_mean, target - target_mean
    covariance = centred_target.T @ centred_source / len(source)
    u, singular, vt = np.linalg.svd(covariance)
    sign = np.eye(3)
    if np.linalg.det(u) * np.linalg.det(vt) < 0:
        sign[2, 2] = -1.0
    rotation = u @ sign @ vt
    variance = (centred_source**2).sum() / len(source)
    if variance <= 0:
        raise CoralmeterError("cannot align VGGT to the scene: its cameras coincide")
    scale = float(np.trace(np.diag(singular) @ sign) / variance)
    return scale, rotation, target_mean - scale * rotation @ source_mean


def _model_size(width: int, height: int) -> tuple[int, int]:
    return TARGET_WIDTH, int(round(height * (TARGET_WIDTH / width) / PATCH) * PATCH)


def _crop(array: np.ndarray) -> np.ndarray:
    if array.shape[0] <= TARGET_WIDTH:
        return array
    start = (array.shape[0] - TARGET_WIDTH) // 2
    return array[start : start + TARGET_WIDTH]


def _device(name: str) -> torch.device:
    import torch

    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name.startswith("cuda") and not torch.cuda.is_available():
        raise CoralmeterError(f"device {name!r} asked for but CUDA is not available: use device='cpu'")
    return torch.device(name)


def _image(frame: Frame, index: int) -> np.ndarray:
    if frame.image_path is None or not frame.image_path.is_file():
        raise CoralmeterError(f"frame {index} has no image file ({frame.image_path}): the vggt extractor needs RGB images")
    return frame.load_image()


def _masks(frames: list[Frame], shape: torch.Size) -> np.ndarray | None:
    if any(frame.mask_path is None for frame in frames):
        logger.info("vggt: the scene has no masks for every frame; using the black-background filter only")
        return None
    masks = np.stack([preprocess_mask(frame.load_mask()) for frame in frames])
    if masks.shape[1:] != tuple(shape):
        raise CoralmeterError(f"masks resize to {masks.shape[1:]} but images to {tuple(shape)}: masks and images must have the same size")
    return masks


def _forward(model: Any, images: torch.Tensor, device: torch.device) -> dict[str, np.ndarray]:
    """One VGGT pass; returns world_points (S, H, W, 3), world_points_conf (S, H, W), pose_enc (S, 9)."""
    import torch

    if device.type == "cuda":
        dtype = torch.bfloat16 if torch.cuda.get_device_capability(device)[0] >= 8 else torch.float16
    else:
        dtype = torch.float32
    with torch.no_grad(), torch.autocast(device_type=device.type, dtype=dtype, enabled=device.type == "cuda"):
        predictions = model(images.to(device))
    for key in ("world_points", "world_points_conf"):
        if key not in predictions:
            raise CoralmeterError(f"the VGGT model returned no {key!r}: it needs the point head (enable_point=True)")
    output = {key: predictions[key][0].float().cpu().numpy() for key in ("world_points", "world_points_conf")}
    if "pose_enc" in predictions:
        output["pose_enc"] = predictions["pose_enc"][0].float().cpu().numpy()
    return output


def _run_chunks(model: Any, images: torch.Tensor, device: torch.device, chunk_size: int,
                masks: np.ndarray | None) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Point maps (S*H*W, 3), confidence (S, H, W) and pose encodings (S, 9) of all frames."""
    count = len(images)
    if chunk_size <= 0 or chunk_size >= count:
        output = _forward(model, images, device)
        return output["world_points"].reshape(-1, 3), output["world_points_conf"], output.get("pose_enc")
    first = _forward(model, images[:chunk_size], device)
    points, confidence = [first["world_points"]], [first["world_points_conf"]]
    poses = [first.get("pose_enc")]
    reference = first["world_points"][0].reshape(-1, 3)
    usable = (first["world_points_conf"][0] > np.median(first["world_points_conf"][0])).reshape(-1)
    if masks is not None:
        usable &= masks[0].reshape(-1)
    for start in range(chunk_size, count, chunk_size - 1):
        indices = [0, *range(start, min(start + chunk_size - 1, count))]
        output = _forward(model, images[indices], device)
        scale, rotation, translation = similarity_fit(output["world_points"][0].reshape(-1, 3)[usable], reference[usable])
        aligned = scale * output["world_points"][1:].reshape(-1, 3) @ rotation.T + translation
        points.append(aligned.reshape(output["world_points"][1:].shape))
        confidence.append(output["world_points_conf"][1:])
        poses.append(output["pose_enc"][1:] if "pose_enc" in output else None)
    pose_enc = None if any(p is None for p in poses) or len(points) > 1 else poses[0]
    return np.concatenate(points).reshape(-1, 3), np.concatenate(confidence), pose_enc


def _cameras(pose_enc: np.ndarray | None, shape: torch.Size) -> tuple[list, list] | None:
    """VGGT's extrinsics (S, 3, 4) and intrinsics (S, 3, 3) via ``pose_encoding_to_extri_intri``."""
    import torch

    if pose_enc is None:
        return None
    try:
        from vggt.utils.pose_enc import pose_encoding_to_extri_intri
    except ImportError:
        logger.info("vggt: package not importable, cameras are not decoded")
        return None
    extrinsic, intrinsic = pose_encoding_to_extri_intri(torch.from_numpy(pose_enc)[None], tuple(shape))
    return extrinsic[0].numpy().tolist(), intrinsic[0].numpy().tolist()
