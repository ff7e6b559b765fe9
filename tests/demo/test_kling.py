"""The Kling client against a local HTTP server that speaks the documented shapes."""

import io
import json
import threading
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import ClassVar

import httpx
import jwt
import numpy as np
import pytest

from gen2real.config.schema import KlingConfig
from gen2real.demo.kling import KlingClient, KlingError, decode_video
from gen2real.errors import MissingResourceError

pytestmark = pytest.mark.smoke

AK, SK = "test-access-key", "test-secret-key-of-at-least-32-bytes!"


def _mp4(frames: int = 6, w: int = 64, h: int = 48) -> bytes:
    import av

    buf = io.BytesIO()
    with av.open(buf, mode="w", format="mp4") as c:
        s = c.add_stream("mpeg4", rate=24)
        s.width, s.height, s.pix_fmt = w, h, "yuv420p"
        for i in range(frames):
            img = np.full((h, w, 3), 20 * i, dtype=np.uint8)
            for p in s.encode(av.VideoFrame.from_ndarray(img, format="rgb24")):
                c.mux(p)
        for p in s.encode():
            c.mux(p)
    return buf.getvalue()


class _Kling(BaseHTTPRequestHandler):
    script: ClassVar[list] = []
    seen: ClassVar[list] = []
    video = b""

    def log_message(self, *a):
        pass

    def _auth_ok(self) -> bool:
        token = self.headers.get("Authorization", "").removeprefix("Bearer ")
        try:
            claims = jwt.decode(token, SK, algorithms=["HS256"])
        except jwt.PyJWTError:
            return False
        return claims["iss"] == AK

    def _send(self, code, body, ctype="application/json"):
        data = body if isinstance(body, bytes) else json.dumps(body).encode()
        self.send_response(code)
        self.send_header("Content-Type", ctype)
        self.send_header("Content-Length", str(len(data)))
        self.end_headers()
        self.wfile.write(data)

    def do_POST(self):
        body = json.loads(self.rfile.read(int(self.headers["Content-Length"])))
        self.seen.append(body)
        if not self._auth_ok():
            return self._send(401, {"code": 1000, "message": "Authentication failed"})
        assert self.path == "/v1/videos/image2video" and body["image"] and body["prompt"]
        self._send(
            200,
            {
                "code": 0,
                "message": "SUCCEED",
                "request_id": "r1",
                "data": {"task_id": "t-42", "task_status": "submitted"},
            },
        )

    def do_GET(self):
        if self.path == "/video.mp4":
            return self._send(200, self.video, "video/mp4")
        assert self.path == "/v1/videos/image2video/t-42" and self._auth_ok()
        status = self.script.pop(0) if len(self.script) > 1 else self.script[0]
        data = {"task_id": "t-42", "task_status": status}
        if status == "succeed":
            host, port = self.server.server_address
            data["task_result"] = {"videos": [{"id": "v1", "url": f"http://{host}:{port}/video.mp4", "duration": "5"}]}
        if status == "failed":
            data["task_status_msg"] = "content moderation"
        self._send(200, {"code": 0, "message": "SUCCEED", "data": data})


@pytest.fixture()
def server():
    srv = ThreadingHTTPServer(("127.0.0.1", 0), _Kling)
    _Kling.video = _mp4()
    th = threading.Thread(target=srv.serve_forever, daemon=True)
    th.start()
    yield f"http://127.0.0.1:{srv.server_address[1]}"
    srv.shutdown()


def _client(base, key=AK, secret=SK, timeout=60.0):
    cfg = KlingConfig(api_base=base, poll_interval=0.01, timeout=timeout)
    return KlingClient(key, secret, cfg, http=httpx.Client(timeout=10), sleep=lambda s: None)


def test_submit_poll_download_decode(server):
    _Kling.script = ["submitted", "processing", "processing", "succeed"]
    image = np.zeros((48, 64, 3), dtype=np.uint8)
    frames, fps = _client(server).generate(image, "pick up the mug by its handle")
    assert frames.shape == (6, 48, 64, 3) and frames.dtype == np.uint8 and fps == 24.0
    assert frames[-1].mean() > frames[0].mean()  # the frames are the video's, in order
    assert _Kling.seen[-1]["prompt"] == "pick up the mug by its handle"


def test_failed_task_and_bad_key_are_clear_errors(server):
    _Kling.script = ["processing", "failed"]
    with pytest.raises(KlingError, match="content moderation"):
        _client(server).generate(np.zeros((48, 64, 3), np.uint8), "x")
    with pytest.raises(KlingError, match="Authentication failed"):
        _client(server, secret="a-wrong-secret-that-is-long-enough-for-hs256").generate(
            np.zeros((48, 64, 3), np.uint8), "x"
        )


def test_deadline(server):
    _Kling.script = ["processing"]
    with pytest.raises(KlingError, match="deadline"):
        _client(server, timeout=0.05).wait("t-42")


def test_without_keys_or_offline():
    with pytest.raises(MissingResourceError, match="KLING_ACCESS_KEY"):
        KlingClient.from_env(KlingConfig(), environ={})
    offline = _client("http://127.0.0.1:9")  # nothing listens on the discard port
    with pytest.raises(KlingError, match="cannot reach"):
        offline.submit(np.zeros((8, 8, 3), np.uint8), "x")


def test_corrupt_video_is_refused():
    with pytest.raises(KlingError, match=r"cannot be decoded|no frames"):
        decode_video(b"\x00\x00\x00\x18ftypmp42 garbage")
