"""What identifies a stage's backend, for its cache key, and what a backend needs before a run.

* :func:`weights_identity`: the content hash of a weights file or folder (a folder: every file in
  it, by sorted relative path and content SHA-256), memoised per file by (absolute path, size,
  mtime) so that a large model is read once, not on every cache-key computation.
* :func:`backend_identity`: the JSON-able identity of a stage config's backend: its name, plus the
  weights identity of any weights it reads, or the service it calls and the model that service runs.
* :func:`check_backend`: everything knowable before the first stage runs about a backend's needs
  (weights folder present and readable, service URL well-formed, API keys set), as one clear error
  that names the config key and the fix.

The config sections are those of :class:`gen2real.config.schema.Gen2RealConfig`; backends are
recognised by the config's type (:class:`DepthConfig`, :class:`ParseConfig`, :class:`VideoConfig`),
every other config by its ``backend`` or ``method`` field.
"""

from __future__ import annotations

import hashlib
import importlib.util
import json
import logging
import os
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

from gen2real.config.schema import AdapterConfig, DepthConfig, ParseConfig, PIOMConfig, VideoConfig
from gen2real.errors import ConfigError, MissingResourceError
from gen2real.home import Home

logger = logging.getLogger("gen2real.identity")

#: names skipped inside a weights folder: version control and caches, which change without the model changing
SKIPPED_NAMES = frozenset({".git", ".hg", ".svn", "__pycache__", ".cache", ".ipynb_checkpoints", ".DS_Store"})
#: where HaMeR's checkpoint lies inside its checkout (gen2real.perception.adapters.HamerAdapter)
HAMER_CHECKPOINT = Path("_DATA") / "hamer_ckpts" / "checkpoints" / "hamer.ckpt"
#: the files a network depth model folder must hold (transformers' save_pretrained of model and processor)
DEPTH_MODEL_FILES = ("config.json", "preprocessor_config.json")
#: weight file suffixes transformers loads
WEIGHT_SUFFIXES = (".safetensors", ".bin")
KLING_KEYS = ("KLING_ACCESS_KEY", "KLING_SECRET_KEY")
_CHUNK = 1 << 20  # bytes per read while hashing


# -- weights identity ----------------------------------------------------------------------------
def default_memo_dir(environ: Mapping[str, str] | None = None) -> Path:
    """``<GEN2REAL_HOME>/cache/weights-memo``: where per-file content hashes are remembered."""
    return Home.from_env(dict(environ) if environ is not None else None).root / "cache" / "weights-memo"


def file_sha256(path: Path) -> str:
    """The SHA-256 (hex) of a file's content, read in 1 MiB chunks (the one place files are hashed)."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        while chunk := f.read(_CHUNK):
            h.update(chunk)
    return h.hexdigest()


class _Memo:
    """Per-file content hashes under ``memo_dir``, one small JSON file per hashed file.

    An entry is ``{"path", "size", "mtime_ns", "sha256"}`` and is trusted only while the file's
    absolute path, size and mtime (ns) are unchanged. Entries are written atomically (temporary
    file, then rename), so two processes hashing at once at worst both hash; a memo that cannot
    be written only costs a rehash next time.
    """

    def __init__(self, memo_dir: Path):
        self.dir = memo_dir

    def _entry(self, path: Path) -> Path:
        return self.dir / (hashlib.sha256(str(path).encode()).hexdigest()[:32] + ".json")

    def sha256(self, path: Path, st: os.stat_result) -> str:
        entry = self._entry(path)
        try:
            memo = json.loads(entry.read_text())
            if (memo.get("path"), memo.get("size"), memo.get("mtime_ns")) == (str(path), st.st_size, st.st_mtime_ns):
                return str(memo["sha256"])
        except (OSError, ValueError, KeyError, TypeError):
            pass  # no entry, or a damaged one: hash again
        digest = file_sha256(path)
        record = {"path": str(path), "size": st.st_size, "mtime_ns": st.st_mtime_ns, "sha256": digest}
        try:
            self.dir.mkdir(parents=True, exist_ok=True)
            tmp = entry.with_suffix(f".{os.getpid()}.tmp")
            tmp.write_text(json.dumps(record))
            os.replace(tmp, entry)
        except OSError as exc:
            logger.warning("cannot write the weights memo %s (%s); the file will be hashed again next time", entry, exc)
        return digest


def _walk(root: Path) -> Iterator[tuple[str, Path]]:
    """``(relative POSIX path, absolute path)`` of every file under ``root``, symbolic links followed
    (a Hugging Face cache links into its blobs), each real folder visited once, sorted by path."""
    seen: set[Path] = set()
    found: list[tuple[str, Path]] = []

    def visit(folder: Path, rel: str) -> None:
        real = folder.resolve()
        if real in seen:
            return
        seen.add(real)
        try:
            children = sorted(os.scandir(folder), key=lambda e: e.name)
        except PermissionError as exc:
            raise MissingResourceError(f"cannot list the weights folder {folder} ({exc}); make it readable") from None
        for child in children:
            if child.name in SKIPPED_NAMES or child.name.endswith((".pyc", ".tmp")):
                continue
            child_rel = f"{rel}/{child.name}" if rel else child.name
            if child.is_dir():
                visit(Path(child.path), child_rel)
            elif child.is_file():
                found.append((child_rel, Path(child.path).resolve()))
            # else: a dangling link or a special file holds no weights

    visit(root, "")
    return iter(sorted(found))


def weights_identity(path: str | os.PathLike, memo_dir: str | os.PathLike | None = None, *, key: str = "") -> str:
    """The content identity of a weights file or folder: ``"sha256:<hex>"``.

    A file's identity is its content SHA-256. A folder's is the SHA-256 of the sorted list of
    ``(relative path, content SHA-256)`` of every file in it (version-control and cache folders,
    ``*.pyc`` and ``*.tmp`` skipped), so adding, renaming or changing a file changes it and
    touching one does not. Content hashes are memoised per file by (absolute path, size, mtime)
    under ``memo_dir`` (default :func:`default_memo_dir`): a 1 GB model is read once.

    Args:
        path: a weights file or folder (``~`` expanded).
        memo_dir: where the memo lives.
        key: the config key that named ``path`` (e.g. ``depth.weights_path``), for error messages.

    Raises:
        MissingResourceError: the path does not exist, is an empty folder, or cannot be read.
    """
    p = Path(path).expanduser()
    where = f"{key}={str(path)!r}" if key else repr(str(path))
    try:
        p = p.resolve(strict=True)
    except (FileNotFoundError, RuntimeError):
        raise MissingResourceError(f"weights {where} do not exist; set {key or 'the path'} to a weights file or folder "
                                   "that exists on this machine") from None  # fmt: skip
    memo = _Memo(Path(memo_dir).expanduser() if memo_dir is not None else default_memo_dir())
    try:
        if p.is_file():
            return "sha256:" + memo.sha256(p, p.stat())
        files = [(rel, memo.sha256(f, f.stat())) for rel, f in _walk(p)]
    except PermissionError as exc:
        raise MissingResourceError(f"weights {where} cannot be read ({exc}); make them readable") from None
    if not files:
        raise MissingResourceError(f"the weights folder {where} holds no file; put the model's files in it")
    blob = json.dumps(files, separators=(",", ":"))
    return "sha256:" + hashlib.sha256(blob.encode()).hexdigest()


# -- backend identity ----------------------------------------------------------------------------
def _service_url(url: str) -> str:
    """A service URL in one spelling (no trailing slash), so the same service keeps one key."""
    return url.strip().rstrip("/")


def _adapter_identity(backend: str, cfg: AdapterConfig, key: str, memo_dir: Path | None) -> dict[str, Any]:
    """A network parse backend: the service it calls (which takes precedence, as in the adapters),
    else the identity of its local checkout with weights."""
    if cfg.service_url:
        return {"backend": backend, "service_url": _service_url(cfg.service_url)}
    if cfg.weights_path:
        return {"backend": backend, "weights": weights_identity(cfg.weights_path, memo_dir, key=f"{key}.weights_path")}
    raise MissingResourceError(_adapter_missing(backend, key))


def backend_identity(stage: str, config: Any, memo_dir: str | os.PathLike | None = None) -> dict[str, Any]:
    """What identifies a stage config's backend, for the stage's cache key (JSON-able).

    * depth: ``{"backend"}``; for ``network`` also ``"weights"``, the identity of its model folder.
    * parse: ``{"hand": {...}, "object": {...}}``, each ``{"backend"}``; for ``hamer`` /
      ``foundationpose`` also ``"service_url"`` (when set: the adapter calls the service) or else
      ``"weights"``, the identity of the checkout named by ``weights_path``.
    * video: ``{"backend"}``; for ``kling`` also ``model_name``, ``mode``, ``duration``, ``api_base``.
    * piom: ``{"backend"}``; for ``model`` also ``"weights"`` (the checkpoint's content identity).
    * any other config: ``{"backend": ...}`` or ``{"method": ...}`` from its field of that name,
      ``{}`` when it has neither; plus ``"weights"`` where it names a ``weights_path``.

    Args:
        stage: the stage's name (the config section named in an error about a config of no known type).
        config: the stage's config record.
        memo_dir: the weights memo's folder (default :func:`default_memo_dir`).

    Raises:
        MissingResourceError: a backend's weights are not set, absent or unreadable.
    """
    memo = Path(memo_dir) if memo_dir is not None else None
    if isinstance(config, DepthConfig):
        if config.backend != "network":
            return {"backend": config.backend}
        if not config.weights_path:
            raise MissingResourceError(_DEPTH_MISSING)
        return {"backend": "network", "weights": weights_identity(config.weights_path, memo, key="depth.weights_path")}
    if isinstance(config, ParseConfig):
        hand, obj = config.hand, config.object
        return {
            "hand": (_adapter_identity("hamer", hand.hamer, "parse.hand.hamer", memo)
                     if hand.backend == "hamer" else {"backend": hand.backend}),
            "object": (_adapter_identity("foundationpose", obj.foundationpose, "parse.object.foundationpose", memo)
                       if obj.backend == "foundationpose" else {"backend": obj.backend}),
        }  # fmt: skip
    if isinstance(config, VideoConfig):
        if config.backend != "kling":
            return {"backend": config.backend}
        k = config.kling
        return {"backend": "kling", "model_name": k.model_name, "mode": k.mode, "duration": k.duration,
                "api_base": _service_url(k.api_base)}  # fmt: skip
    if isinstance(config, PIOMConfig):  # the data and training tasks read no checkpoint
        return _piom_identity(config, memo) if stage == "piom" else {}
    found: dict[str, Any] = {}
    for field in ("backend", "method"):
        value = getattr(config, field, None)
        if value is not None:
            found = {field: value}
            break
    weights = getattr(config, "weights_path", None)
    if weights:  # a stage config of another kind that reads weights (e.g. a trained model's)
        found["weights"] = weights_identity(weights, memo, key=f"{stage}.weights_path")
    return found


def _piom_weights_is_artifact(setting: str) -> bool:
    """``piom.weights`` names a PIOMWeights artifact (a hex id or prefix that is no file here)."""
    return len(setting) >= 12 and all(c in "0123456789abcdef" for c in setting) and not Path(setting).exists()


def _piom_identity(config: PIOMConfig, memo: Path | None) -> dict[str, Any]:
    """PIOM: ``{"backend"}``; for ``model`` also ``"weights"``: a PIOMWeights artifact's id (its content
    hash already), or the content identity of the checkpoint file (``shipped`` or a path)."""
    if config.backend != "model":
        return {"backend": config.backend}
    if _piom_weights_is_artifact(config.weights):
        return {"backend": "model", "weights": f"artifact:{config.weights}"}
    from gen2real.piom.weights import resolve_weights

    path, _ = resolve_weights(config.weights)
    return {"backend": "model", "weights": weights_identity(path, memo, key="piom.weights")}


# -- up-front checks -----------------------------------------------------------------------------
_DEPTH_MISSING = (
    "depth.backend=network needs depth.weights_path, a folder holding a Depth Anything model saved with "
    "transformers' save_pretrained() (config.json, weights, preprocessor_config.json); set it with "
    "--set depth.weights_path=FOLDER, or use depth.backend=mono-sim offline"
)


def _adapter_missing(backend: str, key: str) -> str:
    return (f"parse backend {backend} needs {key}.service_url (a running {backend} service) or {key}.weights_path "
            f"(its local checkout with weights); neither is set. Set one, or set the backend back to its "
            "offline default")  # fmt: skip


def _readable_folder(path: str, key: str, what: str) -> Path:
    """``path`` as an existing, listable folder, else the error naming ``key``."""
    p = Path(path).expanduser()
    if not p.exists():
        raise MissingResourceError(f"{key}={path!r} does not exist; {what}")
    if not p.is_dir():
        raise ConfigError(f"{key}={path!r} is a file, not a folder; {what}")
    if not os.access(p, os.R_OK | os.X_OK):
        raise MissingResourceError(f"{key}={path!r} is not readable by this user; make it readable (chmod) or {what}")
    return p


def _readable_file(path: Path, key: str, fix: str) -> None:
    if not path.is_file():
        raise MissingResourceError(f"{key}: {path} is missing; {fix}")
    if not os.access(path, os.R_OK):
        raise MissingResourceError(f"{key}: {path} is not readable by this user; make it readable (chmod)")


def _check_weights_path(path: str, key: str) -> None:
    """A weights file or folder that exists and is readable."""
    p = Path(path).expanduser()
    if not p.exists():
        raise MissingResourceError(f"{key}={path!r} does not exist; point it at the weights file or folder")
    if not os.access(p, os.R_OK | (os.X_OK if p.is_dir() else 0)):
        raise MissingResourceError(f"{key}={path!r} is not readable by this user; make it readable (chmod)")


def _check_url(url: str, key: str) -> None:
    parts = urlsplit(url.strip())
    if parts.scheme not in ("http", "https") or not parts.hostname:
        raise ConfigError(f"{key}={url!r} is not an http(s) URL with a host; write it as e.g. http://localhost:8000")
    try:
        parts.port  # noqa: B018 - a bad port raises only when read
    except ValueError as exc:
        raise ConfigError(f"{key}={url!r} has a bad port ({exc}); write it as e.g. http://localhost:8000") from None


def _has_module(name: str) -> bool:
    try:
        return importlib.util.find_spec(name) is not None
    except (ImportError, ValueError):
        return False


def _check_depth(config: DepthConfig) -> None:
    if config.backend != "network":
        return
    if not config.weights_path:
        raise MissingResourceError(_DEPTH_MISSING)
    how = "save a Depth Anything model and its image processor there with save_pretrained()"
    folder = _readable_folder(config.weights_path, "depth.weights_path", how)
    for name in DEPTH_MODEL_FILES:
        _readable_file(folder / name, "depth.weights_path", f"the folder must hold a transformers model: {how}")
    try:
        json.loads((folder / "config.json").read_text())
    except ValueError as exc:
        raise MissingResourceError(
            f"depth.weights_path: {folder / 'config.json'} is not valid JSON ({exc}); {how}"
        ) from None
    weights = [p for p in folder.iterdir() if p.name.endswith(WEIGHT_SUFFIXES)]
    if not weights:
        raise MissingResourceError(
            f"depth.weights_path: {folder} holds no weights file (*.safetensors or *.bin); {how}"
        )
    for p in weights:
        _readable_file(p, "depth.weights_path", how)
    if not _has_module("transformers"):
        raise MissingResourceError("depth.backend=network needs the `transformers` package: "
                                   "pip install 'gen2real[network]'")  # fmt: skip


def _check_adapter(backend: str, cfg: AdapterConfig, key: str) -> None:
    if cfg.service_url:
        _check_url(cfg.service_url, f"{key}.service_url")
        return
    if not cfg.weights_path:
        raise MissingResourceError(_adapter_missing(backend, key))
    if backend == "foundationpose":  # the adapter runs FoundationPose only as a service
        raise ConfigError(f"{key}.weights_path is set but {key}.service_url is not; FoundationPose "
                          "runs only on CUDA through its own nvdiffrast build, so start it as a service from that "
                          f"checkout and set {key}.service_url")  # fmt: skip
    folder = _readable_folder(cfg.weights_path, f"{key}.weights_path", "point it at a HaMeR checkout")
    _readable_file(folder / HAMER_CHECKPOINT, f"{key}.weights_path", "run HaMeR's fetch_demo_data.sh in the checkout")
    if not _has_module("hamer"):
        raise MissingResourceError(f"{key}.weights_path needs the `hamer` package: install HaMeR from "
                                   f"its checkout (pip install -e {folder}), or run it as a service and set "
                                   f"{key}.service_url")  # fmt: skip


def _check_video(config: VideoConfig, environ: Mapping[str, str]) -> None:
    if config.backend != "kling":
        return
    _check_url(config.kling.api_base, "video.kling.api_base")
    missing = [k for k in KLING_KEYS if not environ.get(k)]
    if missing:
        raise MissingResourceError(f"video.backend=kling needs a Kling AI API key: set "
                                   f"{' and '.join(missing)} (from the Kling AI developer console), or use "
                                   "video.backend=synthetic offline")  # fmt: skip


def check_backend(stage: str, config: Any, environ: Mapping[str, str] = os.environ) -> None:
    """Check, before any stage runs, what a stage's backend needs and can be known up front.

    * depth ``network``: ``depth.weights_path`` set, a readable folder holding ``config.json`` (valid
      JSON), ``preprocessor_config.json`` and a weights file; ``transformers`` installed.
    * parse ``hamer`` / ``foundationpose``: a service URL that is http(s) with a host, or (HaMeR
      only) a readable checkout holding its checkpoint and the ``hamer`` package installed.
    * video ``kling``: ``video.kling.api_base`` an http(s) URL, KLING_ACCESS_KEY and KLING_SECRET_KEY set.
    * piom ``model``: the checkpoint ``piom.weights`` names exists (``shipped`` or a path).
    * any other config naming a ``weights_path``: that file or folder exists and is readable.

    The messages name the config key, not the stage: the caller says which stage failed.

    Args:
        stage: the stage's name (the config section of a config of no known type, e.g. ``piom``).
        config: the stage's config record; configs without such a backend pass.
        environ: the environment the API keys are read from.

    Raises:
        MissingResourceError: weights, a package or a key is absent (the message says how to supply it).
        ConfigError: a value is malformed (the message names the key).
    """
    if isinstance(config, DepthConfig):
        _check_depth(config)
    elif isinstance(config, ParseConfig):
        if config.hand.backend == "hamer":
            _check_adapter("hamer", config.hand.hamer, "parse.hand.hamer")
        if config.object.backend == "foundationpose":
            _check_adapter("foundationpose", config.object.foundationpose, "parse.object.foundationpose")
    elif isinstance(config, VideoConfig):
        _check_video(config, environ)
    elif isinstance(config, PIOMConfig):
        if config.backend == "model" and not _piom_weights_is_artifact(config.weights):
            from gen2real.piom.weights import resolve_weights

            resolve_weights(config.weights)  # a PIOMWeights id is checked against the store when the stage runs
    elif getattr(config, "weights_path", None):  # another stage config that reads weights
        _check_weights_path(config.weights_path, f"{stage}.weights_path")


__all__ = ["backend_identity", "check_backend", "default_memo_dir", "file_sha256", "weights_identity"]
