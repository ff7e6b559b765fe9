"""The ``network`` depth backend end to end on tiny Depth Anything models this test builds and
saves itself (random weights, calibrated so the output is positive and varies over the image).

A model that is right up to scale (the truth is defined as ``0.4 / its disparity``) must come out
of :class:`DepthNetwork` and :func:`align_depth` as metric depth: that holds only if the backend
inverts a relative (disparity) model, resizes each prediction back to the frame and keeps the
frames in order across batches; a ``metric`` model's output must pass through uninverted.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("transformers", reason="the network depth backend needs transformers: pip install -e '.[dev]'")

import torch

from gen2real.config.schema import DepthAlignConfig, DepthConfig
from gen2real.depth.align import align_depth, depth_metrics
from gen2real.depth.network import (
    DepthNetwork,
    DepthNetworkError,
    as_uint8_frames,
    disparity_to_depth,
    output_kind,
)
from gen2real.errors import MissingResourceError

T, H, W = 5, 48, 64  # frames; not a multiple of the 14-pixel patch, so the processor resizes


def make_frames(n: int = T, seed: int = 0) -> np.ndarray:
    """(n, H, W, 3) uint8: colour ramps sliding frame to frame, a textured box in the middle."""
    rng = np.random.default_rng(seed)
    v, u = np.mgrid[0:H, 0:W]
    frames = np.stack([np.stack([3 * u + 9 * t, 4 * v, 255 - 2 * u + 5 * t], -1) % 256 for t in range(n)])
    frames[:, 12:32, 20:44] = rng.integers(0, 256, (n, 20, 24, 3))
    return frames.astype(np.uint8)


def build_tiny_depth_anything(folder, kind: str = "relative", seed: int = 0):
    """A Depth Anything model (2-layer, 32-wide Dinov2 backbone, ~60 k parameters) and its image
    processor, ``save_pretrained`` to ``folder``. The head's last convolution is rescaled so that
    on :func:`make_frames` its pre-activation has mean 1, std 0.2 (``relative``: disparity around 1,
    never clipped by the ReLU) or mean 0, std 0.5 (``metric``: depth through sigmoid * max_depth)."""
    from transformers import DepthAnythingConfig, DepthAnythingForDepthEstimation, Dinov2Config
    from transformers.models.dpt.image_processing_pil_dpt import DPTImageProcessorPil

    torch.manual_seed(seed)
    backbone = Dinov2Config(image_size=56, patch_size=14, hidden_size=32, num_hidden_layers=2, num_attention_heads=2,
                            intermediate_size=64, out_indices=[1, 2], reshape_hidden_states=False,
                            initializer_range=0.2)  # fmt: skip
    config = DepthAnythingConfig(backbone_config=backbone, reassemble_hidden_size=32, reassemble_factors=[2, 1],
                                 neck_hidden_sizes=[8, 16], fusion_hidden_size=16, head_hidden_size=8,
                                 initializer_range=0.2, depth_estimation_type=kind,
                                 max_depth=2 if kind == "metric" else 1)  # fmt: skip
    model = DepthAnythingForDepthEstimation(config).eval()
    processor = DPTImageProcessorPil(size={"height": 56, "width": 56}, keep_aspect_ratio=True, ensure_multiple_of=14)
    seen = []
    hook = model.head.conv3.register_forward_hook(lambda _m, _i, out: seen.append(out.detach()))
    with torch.no_grad():
        model(**processor(images=list(make_frames()), return_tensors="pt"))
        hook.remove()
        pre = torch.cat(seen)
        mean, std = (1.0, 0.2) if kind == "relative" else (0.0, 0.5)
        a = std / float(pre.std())
        model.head.conv3.weight.mul_(a)
        model.head.conv3.bias.mul_(a).add_(mean - a * float(pre.mean()))
    model.save_pretrained(folder)
    processor.save_pretrained(folder)
    return folder


@pytest.fixture(scope="module")
def relative_model(tmp_path_factory):
    return build_tiny_depth_anything(tmp_path_factory.mktemp("depth-anything-relative"), "relative")


@pytest.fixture(scope="module")
def metric_model(tmp_path_factory):
    return build_tiny_depth_anything(tmp_path_factory.mktemp("depth-anything-metric"), "metric")


def test_a_saved_relative_model_predicts_positive_depth_at_the_frames_size(relative_model):
    net = DepthNetwork(str(relative_model))
    assert net.kind == "disparity"
    frames = make_frames()
    raw = net.predict_raw(frames)
    depth = net.predict(frames)
    assert raw.shape == depth.shape == (T, H, W) and depth.dtype == np.float32
    assert np.all(np.isfinite(depth)) and depth.min() > 0
    assert raw.std() > 0.05 and np.abs(np.diff(raw, axis=0)).mean() > 1e-3  # varies over the image and in time
    np.testing.assert_allclose(depth, 1.0 / raw, rtol=1e-6)  # relative disparity, inverted
    # the near pixels (large disparity) are the near ones in depth
    assert np.corrcoef(raw.ravel(), depth.ravel())[0, 1] < -0.9


def test_batches_do_not_change_or_reorder_the_prediction(relative_model):
    frames = make_frames()
    one = DepthNetwork(str(relative_model), batch_size=1).predict(frames)
    uneven = DepthNetwork(str(relative_model), batch_size=2).predict(frames)  # 2 + 2 + 1
    whole = DepthNetwork(str(relative_model), batch_size=8).predict(frames)
    np.testing.assert_allclose(uneven, one, rtol=1e-4, atol=1e-6)
    np.testing.assert_allclose(whole, one, rtol=1e-4, atol=1e-6)
    single = DepthNetwork(str(relative_model)).predict(frames[3:4])
    np.testing.assert_allclose(single[0], one[3], rtol=1e-4, atol=1e-6)


def test_network_depth_of_a_model_right_up_to_scale_aligns_to_metric(relative_model):
    """Truth = 0.4 / disparity: the inverted prediction is the truth up to scale, so alignment
    makes it metric; had the disparity not been inverted, the affine fit could not."""
    net = DepthNetwork(str(relative_model))
    frames = make_frames()
    truth = 0.4 / net.predict_raw(frames)
    assert truth.min() > 0.2 and truth.max() < 1.5  # a table-top scene's range, in metres
    cfg = DepthAlignConfig(per_frame=False)  # one scale for all: the per-frame fit assumes a static scene
    depth, info = align_depth(net.predict(frames), truth[0], cfg, seed=0)
    m = depth_metrics(depth, truth)
    assert m["pixels"] == T * H * W and m["abs_rel"] < 1e-3 and m["delta_1_25"] == 1.0
    assert info["scale"] == pytest.approx(0.4, rel=1e-3) and info["shift"] == pytest.approx(0.0, abs=1e-3)
    uninverted, _ = align_depth(net.predict_raw(frames), truth[0], cfg, seed=0)
    assert depth_metrics(uninverted, truth)["abs_rel"] > 20 * m["abs_rel"]


def test_network_depth_aligns_with_the_intrinsics_as_the_stage_does(relative_model):
    net = DepthNetwork(str(relative_model))
    frames = make_frames()
    truth = 0.4 / net.predict_raw(frames)
    K = np.array([[60.0, 0.0, W / 2], [0.0, 60.0, H / 2], [0.0, 0.0, 1.0]])
    depth, info = align_depth(net.predict(frames), truth[0], DepthAlignConfig(), seed=0, K=K)
    assert info["per_frame"] == "motion" and depth.shape == (T, H, W) and np.all(np.isfinite(depth))
    assert depth_metrics(depth[:1], truth[:1])["abs_rel"] < 1e-3  # the first frame: the global fit alone


def test_a_metric_model_is_passed_through_not_inverted(metric_model):
    net = DepthNetwork(str(metric_model))
    assert net.kind == "depth"
    frames = make_frames()
    depth = net.predict(frames)
    np.testing.assert_array_equal(depth, net.predict_raw(frames))
    assert depth.shape == (T, H, W) and depth.min() > 0 and depth.max() < 2.0  # sigmoid * max_depth


def test_float_frames_in_unit_range_equal_their_uint8_form(relative_model):
    net = DepthNetwork(str(relative_model))
    frames = make_frames(2)
    np.testing.assert_allclose(net.predict(frames.astype(np.float32) / 255.0), net.predict(frames), rtol=1e-6)
    with pytest.raises(ValueError, match=r"\(T, H, W, 3\)"):
        net.predict(frames[..., :2])
    with pytest.raises(ValueError, match="float in"):
        as_uint8_frames(frames.astype(np.float32))  # 0..255 as floats


def test_zero_disparity_is_far_not_infinite_and_all_zero_is_an_error():
    disparity = np.array([[[2.0, 1.0], [0.0, 0.01]]], dtype=np.float32)
    depth = disparity_to_depth(disparity)
    np.testing.assert_allclose(depth, [[[0.5, 1.0], [50.0, 50.0]]])  # floor: 1 % of the largest disparity
    with pytest.raises(DepthNetworkError, match="no positive disparity"):
        disparity_to_depth(np.zeros((2, 3, 3), np.float32))


def test_a_folder_without_the_processor_or_of_an_unknown_model_type_is_a_clear_error(relative_model, tmp_path):
    (tmp_path / "config.json").write_text((relative_model / "config.json").read_text())
    with pytest.raises(MissingResourceError, match="image processor"):
        DepthNetwork(str(tmp_path))

    class Config:
        model_type = "some_segmenter"

    with pytest.raises(MissingResourceError, match="some_segmenter"):
        output_kind(Config())
    assert json.loads((relative_model / "config.json").read_text())["depth_estimation_type"] == "relative"


def _put(store, record, stage: str, parents: dict[str, str] | None = None):
    """Store a hand-made record as the artifact a stage would have written."""
    from artifacts_schema import current_version
    from artifacts_schema.registry import payload_file, record_type
    from gen2real.store import ArtifactDraft

    kind = record_type(type(record))
    with ArtifactDraft(type=kind, schema_version=current_version(kind), stage=stage, stage_version="test",
                       backend="test", parents=parents or {}, seed=0) as draft:  # fmt: skip
        record.write_mcap(draft.path(payload_file(kind)), draft.provenance_fields(), draft.config)
        return store.put(draft).ref


def test_the_depth_stage_runs_the_network_backend_on_a_saved_model(relative_model, home, tmp_path):
    """``depth_task``'s logic (through ``.fn``) on a Video of the test frames and a Scene whose
    first depth frame is the truth: the stored DepthVideo is metric, says it is not simulated,
    and a one-byte change in the model's weights changes the stage's cache key."""
    import shutil

    from artifacts_schema import SceneRecord, VideoRecord
    from artifacts_schema.depth import DepthVideoRecord
    from artifacts_schema.scene import CameraModel
    from tasks.depth import depth_task
    from tasks.runtime import Runtime

    model = tmp_path / "model"
    shutil.copytree(relative_model, model)
    frames = make_frames()
    truth = 0.4 / DepthNetwork(str(model)).predict_raw(frames)
    camera = CameraModel(width=W, height=H, fx=60.0, fy=60.0, cx=W / 2, cy=H / 2, znear=0.05, zfar=3.0)
    T_cam = np.eye(4)
    T_cam[2, 3] = 0.5
    runtime = Runtime.create(home)
    store = runtime.store()
    scene = _put(store, SceneRecord(object_id="025_mug", object_name="mug", collision_asset_id="0" * 64,
                                    source_mesh_sha256="0" * 64, object_mass=0.1, T_world_object=np.eye(4),
                                    T_world_camera=T_cam, camera=camera, table_height=0.0, table_size=(0.8, 0.6),
                                    rgb=frames[0], depth=truth[0]), "scene")  # fmt: skip
    video = _put(store, VideoRecord(object_id="025_mug", scene_id=scene.id, backend="kling", instruction=None,
                                    fps=15.0, rgb=frames, camera=camera, T_world_camera=T_cam), "video")  # fmt: skip
    config = DepthConfig(backend="network", weights_path=str(model), align=DepthAlignConfig(per_frame=False))

    ref = depth_task.fn(video=video, scene=scene, config=config, seed=0, runtime=runtime)
    art = store.get(ref.id)
    m = art.manifest
    assert m.type == "DepthVideo" and m.backend == "network" and m.parents == {"video": video.id, "scene": scene.id}
    assert m.cache_key and m.metrics["frames"] == T and m.metrics["alignment_scale"] == pytest.approx(0.4, rel=1e-3)
    record = store.read(ref, DepthVideoRecord)
    assert not record.simulated and record.depth.shape == (T, H, W)
    assert depth_metrics(record.depth, truth)["abs_rel"] < 1e-3

    _flip = bytearray((model / "model.safetensors").read_bytes())
    _flip[-1] ^= 0x01  # the last byte of the last tensor
    (model / "model.safetensors").write_bytes(bytes(_flip))
    again = depth_task.fn(video=video, scene=scene, config=config, seed=0, runtime=runtime)
    assert store.get(again.id).manifest.cache_key != m.cache_key
