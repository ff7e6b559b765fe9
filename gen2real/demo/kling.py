"""The ``kling`` video backend: a client for Kling AI's image-to-video API.

Documented interface (Kling AI API, v1): authentication is a JWT (HS256, ``iss`` = access key,
signed with the secret key, valid 30 min) sent as ``Authorization: Bearer``. ``POST
{base}/v1/videos/image2video`` with ``{model_name, image (base64), prompt, negative_prompt,
cfg_scale, mode, duration}`` answers ``{code: 0, data: {task_id, task_status}}``; ``GET
{base}/v1/videos/image2video/{task_id}`` answers ``data.task_status`` in ``submitted |
processing | succeed | failed`` and, on success, ``data.task_result.videos[0].url`` (an MP4).
Keys come from ``KLING_ACCESS_KEY`` and ``KLING_SECRET_KEY``.
"""

from __future__ import annotations

import base64
import io
import os
import time
from collections.abc import Callable

import httpx
import jwt
import numpy as np

from gen2real.config.schema import KlingConfig
from gen2real.errors import Gen2RealError, MissingResourceError

NEGATIVE_PROMPT = "blurry, distorted hands, extra fingers, missing fingers, text, watermark, camera shake"


class KlingError(Gen2RealError, RuntimeError):
    """The API refused or failed a generation, or it ran past the deadline."""


def decode_video(data: bytes) -> tuple[np.ndarray, float]:
    """``(frames (T, H, W, 3) uint8, fps)`` of an encoded video (MP4 etc.), via PyAV."""
    import av

    try:
        with av.open(io.BytesIO(data)) as container:
            rate = container.streams.video[0].average_rate
            frames = [f.to_ndarray(format="rgb24") for f in container.decode(video=0)]
    except (av.error.FFmpegError, ValueError) as exc:
        raise KlingError(f"the downloaded video cannot be decoded: {exc}") from exc
    if not frames:
        raise KlingError("the downloaded video holds no frames")
    return np.stack(frames), float(rate) if rate else 0.0


def _png_base64(image: np.ndarray) -> str:
    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(image).save(buf, format="PNG")
    return base64.b64encode(buf.getvalue()).decode()


class KlingClient:
    """Submit the first frame and the instruction, poll with backoff until a deadline, download.

    Args:
        access_key, secret_key: the account's API keys.
        cfg: endpoint, model, mode, duration, poll interval and deadline.
        http: an ``httpx.Client`` (tests pass one aimed at a local server).
        sleep: the wait function (tests pass a fast one).
    """

    def __init__(self, access_key: str, secret_key: str, cfg: KlingConfig, http: httpx.Client | None = None,
                 sleep: Callable[[float], None] = time.sleep):  # fmt: skip
        self.access_key, self.secret_key, self.cfg = access_key, secret_key, cfg
        self.http = http or httpx.Client(timeout=60.0)
        self.sleep = sleep

    @classmethod
    def from_env(cls, cfg: KlingConfig, environ: dict[str, str] | None = None, **kw) -> KlingClient:
        env = os.environ if environ is None else environ
        ak, sk = env.get("KLING_ACCESS_KEY"), env.get("KLING_SECRET_KEY")
        if not ak or not sk:
            raise MissingResourceError(
                "video.backend=kling needs a Kling AI API key: set KLING_ACCESS_KEY and KLING_SECRET_KEY "
                "(from the Kling AI developer console), or use video.backend=synthetic offline"
            )
        return cls(ak, sk, cfg, **kw)

    def _token(self) -> str:
        now = int(time.time())
        return jwt.encode({"iss": self.access_key, "exp": now + 1800, "nbf": now - 5}, self.secret_key,
                          algorithm="HS256", headers={"alg": "HS256", "typ": "JWT"})  # fmt: skip

    def _request(self, method: str, url: str, **kw) -> dict:
        try:
            r = self.http.request(method, url, headers={"Authorization": f"Bearer {self._token()}"}, **kw)
        except httpx.HTTPError as exc:
            raise KlingError(f"cannot reach the Kling API at {self.cfg.api_base}: {exc}") from exc
        try:
            body = r.json()
        except ValueError:
            raise KlingError(f"Kling API answered HTTP {r.status_code} with a non-JSON body") from None
        if r.status_code != 200 or body.get("code", -1) != 0:
            raise KlingError(f"Kling API error (HTTP {r.status_code}, code {body.get('code')}): {body.get('message')}")
        return body["data"]

    def submit(self, image: np.ndarray, prompt: str) -> str:
        data = self._request("POST", f"{self.cfg.api_base}/v1/videos/image2video", json={
            "model_name": self.cfg.model_name, "image": _png_base64(image), "prompt": prompt,
            "negative_prompt": NEGATIVE_PROMPT, "cfg_scale": 0.5, "mode": self.cfg.mode,
            "duration": self.cfg.duration,
        })  # fmt: skip
        return data["task_id"]

    def wait(self, task_id: str) -> str:
        """Poll until the task succeeds (its video URL) or fails, with backoff, until the deadline."""
        deadline = time.monotonic() + self.cfg.timeout
        delay = self.cfg.poll_interval
        while True:
            data = self._request("GET", f"{self.cfg.api_base}/v1/videos/image2video/{task_id}")
            status = data.get("task_status")
            if status == "succeed":
                videos = (data.get("task_result") or {}).get("videos") or []
                if not videos:
                    raise KlingError(f"task {task_id} succeeded without a video")
                return videos[0]["url"]
            if status == "failed":
                raise KlingError(f"task {task_id} failed: {data.get('task_status_msg', 'no reason given')}")
            if time.monotonic() + delay > deadline:
                raise KlingError(f"task {task_id} still {status} after {self.cfg.timeout:.0f} s (the deadline)")
            self.sleep(delay)
            delay = min(delay * 1.5, 60.0)

    def generate(self, image: np.ndarray, prompt: str) -> tuple[np.ndarray, float]:
        """The generated video's ``(frames (T, H, W, 3), fps)``, resized to the input image's size."""
        url = self.wait(self.submit(image, prompt))
        try:
            r = self.http.get(url)
            r.raise_for_status()
        except httpx.HTTPError as exc:
            raise KlingError(f"cannot download the generated video from {url}: {exc}") from exc
        frames, fps = decode_video(r.content)
        h, w = image.shape[:2]
        if frames.shape[1:3] != (h, w):
            from PIL import Image

            frames = np.stack([np.asarray(Image.fromarray(f).resize((w, h), Image.BILINEAR)) for f in frames])
        return frames, fps
