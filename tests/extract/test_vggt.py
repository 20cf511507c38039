"""The vggt adapter, driven by a stub with VGGT's output dict; the real model where installed."""

from __future__ import annotations

import sys

import numpy as np
import pytest
import torch

from coralmeter.errors import CoralmeterError, MissingExtraError
from coralmeter.extract import VGGTOptions, extract_scene
from coralmeter.extract.vggt import extract_vggt, preprocess_image, preprocess_mask, similarity_fit
from coralmeter.io.scene import load_scene


class StubVGGT(torch.nn.Module):
    """Returns VGGT's documented outputs; points and confidence are functions of each image.

    world_points [B, S, H, W, 3], world_points_conf [B, S, H, W] (>= 1, as expp1), depth
    [B, S, H, W, 1], depth_conf [B, S, H, W], pose_enc [B, S, 9], images [B, S, 3, H, W].
    """

    def __init__(self):
        super().__init__()
        self.calls: list[tuple[int, ...]] = []

    def forward(self, images: torch.Tensor) -> dict[str, torch.Tensor]:
        self.calls.append(tuple(images.shape))
        images = images[None] if images.dim() == 4 else images
        batch, frames, _, height, width = images.shape
        v, u = torch.meshgrid(torch.arange(height) / height, torch.arange(width) / width, indexing="ij")
        red, green, blue = images[:, :, 0], images[:, :, 1], images[:, :, 2]
        points = torch.stack([red + u, green + v, blue + red * v], dim=-1)
        confidence = 1.0 + images.sum(dim=2)
        return {
            "world_points": points, "world_points_conf": confidence,
            "depth": points[..., 2:], "depth_conf": confidence,
            "pose_enc": torch.zeros(batch, frames, 9), "images": images,
        }


def test_stub_drives_the_adapter_with_demo_filters(blob_scene):
    stub = StubVGGT()
    cloud = extract_vggt(blob_scene, VGGTOptions(conf_percentile=0.0, max_points=0), model=stub)
    assert stub.calls == [(12, 3, 392, 518)]
    assert cloud.meta["model_resolution"] == [518, 392] and cloud.meta["masks_used"]
    assert cloud.meta["frame"].startswith("vggt_first_camera")
    assert cloud.points.dtype == np.float32 and (cloud.confidence >= 1.0).all()
    scene = load_scene(blob_scene)
    images = np.stack([preprocess_image(frame.load_image()) for frame in scene.frames])
    masks = np.stack([preprocess_mask(frame.load_mask()) for frame in scene.frames])
    expected = masks & ((images.transpose(0, 2, 3, 1) * 255).astype(np.uint8).sum(axis=-1, dtype=int) >= 16)
    assert len(cloud) == expected.sum()
    halved = extract_vggt(blob_scene, VGGTOptions(conf_percentile=50.0, use_masks=False, max_points=0), model=stub)
    assert len(halved) < len(cloud) * 2 and halved.confidence.min() >= np.median(1.0 + images.sum(axis=1))


def test_chunks_share_the_first_frame_and_agree(blob_scene):
    stub = StubVGGT()
    whole = extract_vggt(blob_scene, VGGTOptions(conf_percentile=0.0, max_points=0), model=stub)
    chunked = extract_vggt(blob_scene, VGGTOptions(conf_percentile=0.0, max_points=0, chunk_size=5), model=stub)
    assert [call[0] for call in stub.calls[1:]] == [5, 5, 4]
    np.testing.assert_allclose(np.sort(chunked.points, axis=0), np.sort(whole.points, axis=0), atol=1e-4)


def test_preprocessing_matches_vggt_geometry():
    image = np.zeros((384, 512, 3), dtype=np.uint8)
    assert preprocess_image(image).shape == (3, 392, 518)
    tall = np.zeros((1000, 500), dtype=bool)
    assert preprocess_mask(tall).shape == (518, 518)


def test_similarity_fit_recovers_a_transform():
    rng = np.random.default_rng(0)
    source = rng.normal(size=(20, 3))
    angle = 0.7
    rotation = np.array([[np.cos(angle), -np.sin(angle), 0], [np.sin(angle), np.cos(angle), 0], [0, 0, 1]])
    scale, fitted, translation = similarity_fit(source, 2.5 * source @ rotation.T + [1, 2, 3])
    assert scale == pytest.approx(2.5)
    np.testing.assert_allclose(fitted, rotation, atol=1e-9)
    np.testing.assert_allclose(translation, [1, 2, 3], atol=1e-9)


def test_missing_vggt_is_one_clear_error(blob_scene, monkeypatch):
    monkeypatch.setitem(sys.modules, "vggt", None)
    monkeypatch.setitem(sys.modules, "vggt.models", None)
    monkeypatch.setitem(sys.modules, "vggt.models.vggt", None)
    with pytest.raises(MissingExtraError, match=r'pip install "coralmeter\[vggt\]"'):
        extract_scene(blob_scene, "vggt", weights="/nowhere/model.pt", device="cpu")


def test_scene_without_images_is_refused(blob_scene, tmp_path):
    import shutil

    scene = tmp_path / "scene"
    shutil.copytree(blob_scene, scene)
    shutil.rmtree(scene / "images")
    with pytest.raises(CoralmeterError, match="needs RGB images"):
        extract_vggt(scene, VGGTOptions(device="cpu"), model=StubVGGT())


def test_missing_weights_is_one_clear_error(blob_scene, tmp_path):
    pytest.importorskip("vggt")
    with pytest.raises(CoralmeterError, match="do not exist"):
        extract_scene(blob_scene, "vggt", weights=str(tmp_path / "none.pt"), device="cpu")


@pytest.mark.slow
def test_tiny_random_vggt_end_to_end(blob_scene):
    pytest.importorskip("vggt")
    from vggt.models.aggregator import Aggregator
    from vggt.models.vggt import VGGT

    torch.manual_seed(0)
    model = VGGT(embed_dim=64, enable_track=False)
    model.aggregator = Aggregator(img_size=518, patch_size=14, embed_dim=64, num_heads=4, patch_embed="conv")
    cloud = extract_vggt(blob_scene, VGGTOptions(device="cpu", max_views=3, conf_percentile=0.0), model=model.eval())
    assert len(cloud) > 0 and np.isfinite(cloud.points).all() and (cloud.confidence >= 1.0).all()
    assert len(cloud.meta["vggt_extrinsic"]) == 3
