"""Build and decode Foxglove well-known messages (protobuf) from numpy arrays.

Frames: 4x4 homogeneous transforms ``T_parent_child`` (metres) map child coordinates
into the parent frame. Images are row-major, ``(H, W, 3)`` uint8 RGB or ``(H, W)`` float32.
"""

from __future__ import annotations

import numpy as np
from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration
from foxglove_schemas_protobuf.Color_pb2 import Color
from foxglove_schemas_protobuf.CubePrimitive_pb2 import CubePrimitive
from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.ModelPrimitive_pb2 import ModelPrimitive
from foxglove_schemas_protobuf.Pose_pb2 import Pose
from foxglove_schemas_protobuf.PoseInFrame_pb2 import PoseInFrame
from foxglove_schemas_protobuf.Quaternion_pb2 import Quaternion
from foxglove_schemas_protobuf.RawImage_pb2 import RawImage
from foxglove_schemas_protobuf.SceneEntity_pb2 import SceneEntity
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
from foxglove_schemas_protobuf.Vector3_pb2 import Vector3
from google.protobuf.timestamp_pb2 import Timestamp
from scipy.spatial.transform import Rotation

from artifacts_schema.errors import SchemaError

_IMAGE_ENCODINGS = {
    # encoding: (dtype, channels)
    "rgb8": (np.dtype(np.uint8), 3),
    "mono8": (np.dtype(np.uint8), 1),
    "32FC1": (np.dtype("<f4"), 1),
    "16UC1": (np.dtype("<u2"), 1),
}


def timestamp(t_ns: int) -> Timestamp:
    ts = Timestamp()
    ts.FromNanoseconds(int(t_ns))
    return ts


def _pose(T: np.ndarray) -> Pose:
    T = np.asarray(T, dtype=np.float64)
    x, y, z, w = Rotation.from_matrix(T[:3, :3]).as_quat()
    return Pose(
        position=Vector3(x=T[0, 3], y=T[1, 3], z=T[2, 3]),
        orientation=Quaternion(x=x, y=y, z=z, w=w),
    )


def pose_to_matrix(pose: Pose) -> np.ndarray:
    """A Foxglove ``Pose`` as a 4x4 float64 transform."""
    q = pose.orientation
    T = np.eye(4)
    T[:3, :3] = Rotation.from_quat([q.x, q.y, q.z, q.w]).as_matrix()
    T[:3, 3] = [pose.position.x, pose.position.y, pose.position.z]
    return T


def raw_image(image: np.ndarray, frame_id: str, t_ns: int, encoding: str) -> RawImage:
    """Pack an image exactly (bytes are copied, never converted)."""
    if encoding not in _IMAGE_ENCODINGS:
        raise SchemaError(f"image encoding {encoding!r} not supported; use {sorted(_IMAGE_ENCODINGS)}")
    dtype, channels = _IMAGE_ENCODINGS[encoding]
    arr = np.asarray(image)
    if arr.dtype.kind != dtype.kind or arr.dtype.itemsize != dtype.itemsize:
        raise SchemaError(f"{encoding} image must be {dtype}, got {arr.dtype}")
    if (channels == 1 and arr.ndim != 2) or (channels > 1 and (arr.ndim != 3 or arr.shape[2] != channels)):
        raise SchemaError(f"{encoding} image has shape {arr.shape}")
    arr = np.ascontiguousarray(arr, dtype=dtype)
    h, w = arr.shape[:2]
    return RawImage(
        timestamp=timestamp(t_ns),
        frame_id=frame_id,
        width=w,
        height=h,
        encoding=encoding,
        step=w * channels * dtype.itemsize,
        data=arr.tobytes(),
    )


def decode_raw_image(msg: RawImage) -> np.ndarray:
    """The exact array a :func:`raw_image` message holds."""
    if msg.encoding not in _IMAGE_ENCODINGS:
        raise SchemaError(f"image encoding {msg.encoding!r} not supported")
    dtype, channels = _IMAGE_ENCODINGS[msg.encoding]
    expected = msg.height * msg.width * channels * dtype.itemsize
    if len(msg.data) != expected or msg.step != msg.width * channels * dtype.itemsize:
        raise SchemaError(
            f"RawImage {msg.width}x{msg.height} {msg.encoding} holds {len(msg.data)} bytes, expected {expected}"
        )
    arr = np.frombuffer(msg.data, dtype=dtype)
    shape = (msg.height, msg.width) if channels == 1 else (msg.height, msg.width, channels)
    return arr.reshape(shape).copy()


def camera_calibration(K: np.ndarray, width: int, height: int, frame_id: str, t_ns: int) -> CameraCalibration:
    """A distortion-free pinhole calibration (``frame_id`` is the optical frame)."""
    K = np.asarray(K, dtype=np.float64)
    P = np.zeros((3, 4))
    P[:3, :3] = K
    return CameraCalibration(
        timestamp=timestamp(t_ns),
        frame_id=frame_id,
        width=width,
        height=height,
        distortion_model="plumb_bob",
        D=[0.0] * 5,
        K=K.ravel().tolist(),
        R=np.eye(3).ravel().tolist(),
        P=P.ravel().tolist(),
    )


def frame_transforms(transforms: list[tuple[str, str, np.ndarray]], t_ns: int) -> FrameTransforms:
    """``/tf``: one ``FrameTransform`` per ``(parent, child, T_parent_child)``."""
    out = FrameTransforms()
    for parent, child, T in transforms:
        pose = _pose(T)
        out.transforms.append(
            FrameTransform(
                timestamp=timestamp(t_ns),
                parent_frame_id=parent,
                child_frame_id=child,
                translation=pose.position,
                rotation=pose.orientation,
            )
        )
    return out


def decode_frame_transforms(msg: FrameTransforms) -> dict[tuple[str, str], np.ndarray]:
    """``(parent, child) → T_parent_child`` (float64; rotation through a quaternion)."""
    out = {}
    for tf in msg.transforms:  # field by field: a message decoded from a file has its own classes
        q, t = tf.rotation, tf.translation
        T = np.eye(4)
        T[:3, :3] = Rotation.from_quat([q.x, q.y, q.z, q.w]).as_matrix()
        T[:3, 3] = [t.x, t.y, t.z]
        out[(tf.parent_frame_id, tf.child_frame_id)] = T
    return out


def pose_in_frame(T: np.ndarray, frame_id: str, t_ns: int) -> PoseInFrame:
    return PoseInFrame(timestamp=timestamp(t_ns), frame_id=frame_id, pose=_pose(T))


def _color(rgba) -> Color:
    r, g, b, a = (float(c) for c in rgba)
    return Color(r=r, g=g, b=b, a=a)


def scene_update(
    entity_id: str,
    frame_id: str,
    t_ns: int,
    *,
    meshes: list[tuple[bytes, np.ndarray, tuple[float, float, float, float]]] = (),
    cubes: list[tuple[np.ndarray, tuple[float, float, float], tuple[float, float, float, float]]] = (),
) -> SceneUpdate:
    """A 3-D scene entity: STL meshes ``(stl_bytes, T_frame_mesh, rgba)`` and boxes
    ``(T_frame_box, size_xyz, rgba)``; shown by Foxglove's 3D panel."""
    entity = SceneEntity(timestamp=timestamp(t_ns), frame_id=frame_id, id=entity_id, frame_locked=True)
    for stl, T, rgba in meshes:
        entity.models.append(
            ModelPrimitive(
                pose=_pose(T),
                scale=Vector3(x=1.0, y=1.0, z=1.0),
                color=_color(rgba),
                override_color=True,
                media_type="model/stl",
                data=stl,
            )
        )
    for T, size, rgba in cubes:
        entity.cubes.append(
            CubePrimitive(pose=_pose(T), size=Vector3(x=size[0], y=size[1], z=size[2]), color=_color(rgba))
        )
    return SceneUpdate(entities=[entity])


def skeleton_update(
    entity_id: str,
    frame_id: str,
    t_ns: int,
    points: np.ndarray,
    edges: list[tuple[int, int]],
    rgba=(1.0, 0.55, 0.3, 1.0),
    thickness: float = 0.004,
) -> SceneUpdate:
    """A skeleton as a Foxglove line list (``points`` (K, 3) in ``frame_id``)."""
    from foxglove_schemas_protobuf.LinePrimitive_pb2 import LinePrimitive
    from foxglove_schemas_protobuf.Point3_pb2 import Point3

    line = LinePrimitive(
        type=LinePrimitive.LINE_LIST,
        pose=_pose(np.eye(4)),
        thickness=thickness,
        scale_invariant=False,
        color=_color(rgba),
    )
    for a, b in edges:
        for k in (a, b):
            x, y, z = (float(v) for v in points[k])
            line.points.append(Point3(x=x, y=y, z=z))
    entity = SceneEntity(timestamp=timestamp(t_ns), frame_id=frame_id, id=entity_id, frame_locked=False)
    entity.lines.append(line)
    return SceneUpdate(entities=[entity])


def point_cloud(points: np.ndarray, frame_id: str, t_ns: int):
    """A ``foxglove.PointCloud`` of (N, 3) points in ``frame_id``, float32 x/y/z."""
    from foxglove_schemas_protobuf.PackedElementField_pb2 import PackedElementField
    from foxglove_schemas_protobuf.PointCloud_pb2 import PointCloud

    pts = np.ascontiguousarray(np.asarray(points, dtype=np.float32).reshape(-1, 3))
    f32 = PackedElementField.FLOAT32
    fields = [PackedElementField(name=n, offset=4 * k, type=f32) for k, n in enumerate("xyz")]
    return PointCloud(timestamp=timestamp(t_ns), frame_id=frame_id, pose=_pose(np.eye(4)), point_stride=12,
                      fields=fields, data=pts.tobytes())  # fmt: skip


def decode_point_cloud(msg) -> np.ndarray:
    """(N, 3) float32 points of a ``foxglove.PointCloud`` written by :func:`point_cloud`."""
    names = [f.name for f in msg.fields]
    if names[:3] != ["x", "y", "z"] or msg.point_stride != 12:
        raise SchemaError(f"point cloud layout {names} stride {msg.point_stride} is not x/y/z float32")
    return np.frombuffer(msg.data, dtype=np.float32).reshape(-1, 3).copy()
