"""HaMeR and FoundationPose adapters against recorded responses of their documented output formats."""

from __future__ import annotations

import json
import threading
from http.server import BaseHTTPRequestHandler, HTTPServer
from typing import ClassVar

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from gen2real.config.schema import AdapterConfig, ObjectParseConfig
from gen2real.errors import MissingResourceError
from gen2real.hand import HandModel, JointLimits, mano_to_openpose
from gen2real.perception.adapters import FoundationPoseAdapter, HamerAdapter


class _Recorded(BaseHTTPRequestHandler):
    responses: ClassVar[dict[str, list[dict]]] = {}
    requests: ClassVar[list[tuple[str, dict]]] = []

    def do_POST(self):
        body = json.loads(self.rfile.read(int(self.headers["Content-Length"])))
        type(self).requests.append((self.path, body))
        queue = type(self).responses[self.path]
        payload = json.dumps(queue.pop(0) if len(queue) > 1 else queue[0]).encode()
        self.send_response(200)
        self.send_header("Content-Type", "application/json")
        self.send_header("Content-Length", str(len(payload)))
        self.end_headers()
        self.wfile.write(payload)

    def log_message(self, *args):
        pass


@pytest.fixture()
def service():
    server = HTTPServer(("127.0.0.1", 0), _Recorded)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    _Recorded.requests = []
    yield server, f"http://127.0.0.1:{server.server_address[1]}"
    server.shutdown()


def _hand_keypoints() -> np.ndarray:
    model, limits = HandModel(n_points=50, dtype=torch.float64), JointLimits(dtype=torch.float64)
    orient = torch.as_tensor(Rotation.from_euler("xyz", [20, -30, 60], degrees=True).as_rotvec())
    out = model(
        orient, limits.flexion_pose(0.3), torch.tensor([0.03, -0.02, 0.45], dtype=torch.float64), with_points=False
    )
    return out.keypoints.numpy()


def test_hamer_adapter_reads_the_documented_output(service):
    _, url = service
    kp = _hand_keypoints()  # camera frame, MANO order
    cam_t = np.array([0.03, -0.02, 0.45])
    focal = 5000.0 / 256 * 320  # HaMeR's scaled focal length for a 320-pixel-wide image
    fx = 257.34
    # what HaMeR returns: OpenPose-order keypoints relative to pred_cam_t_full, whose depth is for its focal
    rel = mano_to_openpose(kp) - cam_t
    cam_full = cam_t * np.array([1.0, 1.0, focal / fx])
    rel_full = rel * np.array([1.0, 1.0, focal / fx])
    recorded = {"pred_keypoints_3d": [rel_full.tolist()], "pred_cam_t_full": [cam_full.tolist()],
                "pred_mano_params": {"global_orient": [np.eye(3)[None].tolist()], "hand_pose": [np.tile(np.eye(3), (15, 1, 1)).tolist()],  # noqa: E501
                                     "betas": [[0.0] * 10]},
                "focal_length": focal}  # fmt: skip
    _Recorded.responses = {"/predict": [recorded]}
    rgb = np.zeros((2, 240, 320, 3), np.uint8)
    masks = [np.zeros((240, 320), bool), np.zeros((240, 320), bool)]
    masks[0][100:150, 120:200] = True  # frame 1: no hand
    K = np.array([[fx, 0, 159.5], [0, fx, 119.5], [0, 0, 1]])
    fit = HamerAdapter(AdapterConfig(service_url=url)).parse(rgb, np.ones((2, 240, 320), np.float32), K, masks,
                                                             fps=8.0)  # fmt: skip
    assert fit.trajectory.valid.tolist() == [True, False]
    assert np.abs(fit.trajectory.keypoints[0] - kp).max() < 0.004  # our hand model fitted to HaMeR's keypoints
    path, body = _Recorded.requests[0]
    assert path == "/predict" and body["right"] and len(body["bbox"]) == 4 and body["focal_length"] == fx


def test_foundationpose_adapter_reads_the_documented_output(service):
    from tests.perception.conftest import render, to_camera

    _, url = service
    c = render(3, hand=False)
    poses = [to_camera(c.T_world_camera[i], c.T_world_object[i]) for i in range(3)]
    _Recorded.responses = {
        "/register": [{"pose": poses[0].tolist()}],
        "/track": [{"pose": p.tolist()} for p in poses[1:]],
    }
    track = FoundationPoseAdapter(AdapterConfig(service_url=url), ObjectParseConfig()).track(
        c.rgb, c.depth, c.K, c.mesh, fps=c.fps
    )
    assert np.allclose(track.trajectory.T_object, np.stack(poses))
    assert track.trajectory.valid.all() and track.method == ["register", "track", "track"]
    assert [p for p, _ in _Recorded.requests] == ["/register", "/track", "/track"]
    assert "mask" in _Recorded.requests[0][1] and "mesh_stl" in _Recorded.requests[0][1]


def test_adapters_without_service_or_weights_say_what_to_supply(tmp_path):
    with pytest.raises(MissingResourceError, match="service_url"):
        HamerAdapter(AdapterConfig())
    with pytest.raises(MissingResourceError, match="does not exist"):
        FoundationPoseAdapter(AdapterConfig(weights_path=str(tmp_path / "nope")))
    with pytest.raises(MissingResourceError, match="did not answer"):
        HamerAdapter(AdapterConfig(service_url="http://127.0.0.1:9", timeout=2))._predict_service(
            np.zeros((4, 4, 3), np.uint8), [0, 0, 4, 4], 100.0
        )
