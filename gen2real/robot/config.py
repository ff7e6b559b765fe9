"""Robot hand configs (``configs/robots/*.yaml``): a URDF/MJCF model plus the names that matter.

``RobotConfig.load(name_or_path)`` validates the file against the model and the human hand's
topology; ``.build()`` returns the runtime :class:`~gen2real.robot.kinematics.HandKinematics`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Literal

import mujoco
import numpy as np
import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from gen2real.errors import ConfigError
from gen2real.hand.topology import JOINT_NAMES, KEYPOINT_NAMES


def robot_names() -> list[str]:
    """The robot configs in ``configs/robots/`` (what ``retarget.robot`` may name)."""
    from gen2real.config.loader import CONFIG_DIR

    return sorted(p.stem for p in (CONFIG_DIR / "robots").glob("*.yaml"))


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class Coupling(_Strict):
    follower: str
    source: str
    multiplier: float
    offset: float = 0.0


class JointMapEntry(_Strict):
    robot: str
    human: list[str]
    component: Literal["flexion", "abduction", "twist"]
    scale: float = 1.0
    offset: float = 0.0


class HandRegister(_Strict):
    """One degree of freedom of the real hand's register block: the simulated actuator it is, and
    the linear map between that actuator's joint angle (rad) and the register's 0-1000."""

    actuator: str
    q_open: float
    q_closed: float
    open: int = Field(1000, ge=0, le=1000)
    closed: int = Field(0, ge=0, le=1000)
    newton_per_force_unit: float | None = Field(
        None, gt=0.0, description="N of fingertip force per FORCE_ACT unit of this dof (default: the hand's)"
    )

    def to_register(self, q):
        """Register values (ints in 0-1000) of joint angles ``q`` (rad), clipped to the stroke."""
        u = np.clip((np.asarray(q, dtype=float) - self.q_open) / (self.q_closed - self.q_open), 0.0, 1.0)
        return np.rint(self.open + u * (self.closed - self.open)).astype(int)

    def to_angle(self, reg):
        """Joint angles (rad) of register values."""
        u = (np.asarray(reg, dtype=float) - self.open) / (self.closed - self.open)
        return self.q_open + np.clip(u, 0.0, 1.0) * (self.q_closed - self.q_open)


class HandHardware(_Strict):
    """How the real hand is driven (gen2real/rollout/inspire.py): its protocol, and its register
    order with each degree of freedom's calibration."""

    protocol: Literal["inspire-rh56"] = "inspire-rh56"
    dofs: list[HandRegister]
    newton_per_force_unit: float = Field(0.0075, gt=0.0, description="N of fingertip force per FORCE_ACT unit")

    def force_units(self) -> np.ndarray:
        """(dofs,) N of fingertip force per FORCE_ACT unit, each dof's own or the hand's."""
        return np.array([d.newton_per_force_unit or self.newton_per_force_unit for d in self.dofs])


class RobotConfig(_Strict):
    name: str
    model: str
    wrist_body: str
    joints: list[str]
    actuators: dict[str, str]
    couplings: list[Coupling] = []
    fingertips: dict[str, str]
    human_wrist_axes_in_robot: list[list[float]]
    joint_map: list[JointMapEntry] = []
    keypoints: dict[str, str] = {}
    """Finger-shape keypoints: robot link frame -> human keypoint (MCP / PIP / IP joints), matched
    with ``retarget.shape_weight`` besides the fingertips."""
    opposition_actuator: str | None = None
    """The actuator that turns the thumb to face the fingers (grasp closure searches it when
    the thumb misses the object)."""
    closing_actuators: list[str] = []
    """Actuators that close the hand on an object as their value rises (grasp closure of the
    control anchor); empty: all of them."""
    hardware: HandHardware | None = None
    """The real hand's registers and their calibration (rollout on hardware); ``None``: a hand with
    no driver (simulation only)."""
    source: str = ""
    """The YAML file this config came from (set by :meth:`load`)."""

    @model_validator(mode="after")
    def _names(self) -> RobotConfig:
        joints = set(self.joints)
        for act, j in self.actuators.items():
            if j not in joints:
                raise ValueError(f"actuator {act} drives unknown joint {j!r}")
        for link, kp in self.keypoints.items():
            if kp not in KEYPOINT_NAMES:
                raise ValueError(f"keypoint {link} maps to unknown human keypoint {kp!r}")
        for a in self.closing_actuators + ([self.opposition_actuator] if self.opposition_actuator else []):
            if a not in self.actuators:
                raise ValueError(
                    f"closing/opposition actuator {a!r} is not one of the actuators {list(self.actuators)}"
                )
        for c in self.couplings:
            if c.follower not in joints or c.source not in joints:
                raise ValueError(f"coupling {c.follower} <- {c.source} names a joint the hand does not have")
        for site, kp in self.fingertips.items():
            if kp not in KEYPOINT_NAMES:
                raise ValueError(f"fingertip {site} maps to unknown human keypoint {kp!r}")
        for e in self.joint_map:
            if e.robot not in joints:
                raise ValueError(f"joint_map names unknown robot joint {e.robot!r}")
            bad = [h for h in e.human if h not in JOINT_NAMES]
            if bad:
                raise ValueError(f"joint_map for {e.robot} names unknown human joints {bad}")
        if self.hardware is not None:
            names = [d.actuator for d in self.hardware.dofs]
            if sorted(names) != sorted(self.actuators):
                raise ValueError(f"hardware.dofs {names} must name each actuator {list(self.actuators)} once")
            for d in self.hardware.dofs:
                if d.q_open == d.q_closed or d.open == d.closed:
                    raise ValueError(f"hardware dof {d.actuator}: its open and closed ends must differ")
        R = np.asarray(self.human_wrist_axes_in_robot, dtype=float)
        if R.shape != (3, 3) or not np.allclose(R @ R.T, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0:
            raise ValueError("human_wrist_axes_in_robot must be a 3x3 rotation")
        return self

    @classmethod
    def load(cls, name_or_path: str | Path) -> RobotConfig:
        from gen2real.config.loader import CONFIG_DIR

        path = Path(name_or_path)
        if not path.suffix:
            path = CONFIG_DIR / "robots" / f"{name_or_path}.yaml"
        if not path.exists():
            raise ConfigError(f"no robot config {name_or_path!r}; known robots: {', '.join(robot_names())}")
        try:
            data = yaml.safe_load(path.read_text())
            cfg = cls.model_validate({**data, "source": str(path)})
        except (yaml.YAMLError, ValidationError) as exc:
            raise ConfigError(f"robot config {path} is invalid: {exc}") from None
        cfg.check_model()
        return cfg

    def digest(self) -> str:
        """SHA-256 over the config's content and the model file's bytes: what the robot is."""
        import hashlib
        import json

        h = hashlib.sha256(json.dumps(self.model_dump(mode="json", exclude={"source"}), sort_keys=True).encode())
        h.update(self.model_path.read_bytes())
        return h.hexdigest()

    @property
    def model_path(self) -> Path:
        if self.model.startswith("package://"):
            import gen2real

            return Path(gen2real.__file__).resolve().parents[1] / self.model.removeprefix("package://")
        return (Path(self.source).parent / self.model).resolve()

    def full_joints(self, actuated):
        """All joints (this config's joint order) from actuated values ``(..., A)`` (actuator
        order) through the couplings; numpy."""
        a = np.asarray(actuated, dtype=np.float64)
        q = np.zeros((*a.shape[:-1], len(self.joints)))
        for i, j in enumerate(self.actuated):
            q[..., self.joints.index(j)] = a[..., i]
        for c in self.couplings:
            q[..., self.joints.index(c.follower)] = c.multiplier * q[..., self.joints.index(c.source)] + c.offset
        return q

    @property
    def actuated(self) -> tuple[str, ...]:
        return tuple(self.actuators.values())

    def couplings_by_source(self) -> dict[str, list[tuple[str, float, float]]]:
        out: dict[str, list[tuple[str, float, float]]] = {}
        for c in self.couplings:
            out.setdefault(c.source, []).append((c.follower, c.multiplier, c.offset))
        return out

    def check_model(self) -> None:
        """Every named joint, body and fingertip exists in the model file."""
        path = self.model_path
        if not path.exists():
            raise ConfigError(f"robot {self.name}: model file {path} not found")
        if path.suffix.lower() == ".urdf":
            import pytorch_kinematics as pk

            chain = pk.build_chain_from_urdf(path.read_bytes())
            names = set(chain.get_joint_parameter_names())
            for j in self.joints:
                if j not in names:
                    raise ConfigError(f"robot {self.name}: joint {j!r} is not in {path.name}")
            for link in self.fingertips:
                if chain.find_frame(link) is None:
                    raise ConfigError(f"robot {self.name}: fingertip link {link!r} is not in {path.name}")
            for link in self.keypoints:
                if chain.find_frame(link) is None:
                    raise ConfigError(f"robot {self.name}: keypoint link {link!r} is not in {path.name}")
            return
        m = mujoco.MjModel.from_xml_path(str(path))
        for j in self.joints:
            if mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, j) < 0:
                raise ConfigError(f"robot {self.name}: joint {j!r} is not in {path.name}")
        if mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, self.wrist_body) < 0:
            raise ConfigError(f"robot {self.name}: wrist body {self.wrist_body!r} is not in {path.name}")
        for site in self.fingertips:
            if mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, site) < 0:
                raise ConfigError(f"robot {self.name}: fingertip site {site!r} is not in {path.name}")
        for body in self.keypoints:
            if mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, body) < 0:
                raise ConfigError(f"robot {self.name}: keypoint body {body!r} is not in {path.name}")

    def check_simulation(self) -> None:
        """What the grasping environment (policy, evaluate, the sim twin) needs of the model,
        checkable before any stage runs: an MJCF hand with the floating wrist joints, and each
        configured actuator a joint actuator of the model on its configured joint."""
        from gen2real.robot.render import WRIST_JOINTS

        path = self.model_path
        if path.suffix.lower() == ".urdf":
            raise ConfigError(
                f"robot {self.name}: the grasping environment (policy, evaluate) needs an MJCF hand with the floating "
                f"wrist joints {', '.join(WRIST_JOINTS)}; {path.name} is a URDF (it retargets, so --until retarget "
                "works): write the hand as MJCF with those joints (see gen2real/robot/assets/tri_right.xml)"
            )
        m = mujoco.MjModel.from_xml_path(str(path))
        missing = [j for j in WRIST_JOINTS if mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, j) < 0]
        if missing:
            raise ConfigError(
                f"robot {self.name}: {path.name} lacks the floating wrist joints {', '.join(missing)} the grasping "
                f"environment drives (three slides then three hinges on the {self.wrist_body!r} body, as in "
                "gen2real/robot/assets/tri_right.xml)"
            )
        for act, joint in self.actuators.items():
            i = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, act)
            if i < 0:
                raise ConfigError(
                    f"robot {self.name}: actuator {act!r} is not in {path.name}; the grasping environment drives the "
                    f"hand through the model's own actuators ({', '.join(m.actuator(k).name for k in range(m.nu))})"
                )
            by_joint = m.actuator_trntype[i] == mujoco.mjtTrn.mjTRN_JOINT
            on = m.joint(int(m.actuator_trnid[i, 0])).name if by_joint else None
            if on != joint:
                raise ConfigError(f"robot {self.name}: actuator {act!r} in {path.name} drives {on!r}, not {joint!r}")

    def build(self, dtype=None):
        """The runtime kinematics (pytorch-kinematics chain + couplings + fingertips)."""
        import torch

        from gen2real.robot.kinematics import HandKinematics

        return HandKinematics(self.model_path, self.wrist_body, self.actuated, self.couplings_by_source(),
                              tuple(self.fingertips), dtype or torch.float64)  # fmt: skip
