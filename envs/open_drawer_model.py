"""The open-drawer MuJoCo model: gymnasium-robotics' Franka Panda attached to the project's cabinet.

The Franka MJCF and meshes are read at run time from the installed ``gymnasium_robotics`` package
(``envs/assets/kitchen_franka/franka_assets``); the cabinet is ``envs/assets/cabinet.xml``. Both are
composed with :class:`mujoco.MjSpec`: the robot is attached to the scene at the pose of the original
task (IsaacGymEnvs FrankaCabinet: base at (1, 0, 0), turned by pi about z to face the cabinet).

Joint conventions. That MJCF (Vikash Kumar's Franka) builds link6 and link7 with an extra rotation
about the joint axis compared with the Franka URDF that IsaacGym loads: ``euler="1.57 0 1.57"``
instead of ``rpy="pi/2 0 0"`` for link6 and ``euler="1.57 0 0.7854"`` instead of ``rpy="pi/2 0 0"``
for link7. A fixed rotation about the joint axis commutes with the joint rotation, so the two models
put every link in the same place when ``q_mujoco = q_urdf + JOINT_OFFSET`` with
``JOINT_OFFSET = (0, 0, 0, 0, 0, -1.57, -0.7854, 0, 0)``. The default pose and the joint limits of
the original (URDF limits, which also set the observation's scaling) are mapped through that offset,
so the start configuration, the reachable set and the scaled joint observation are the original's.
:func:`urdf_link7_pose` (the URDF chain as Denavit-Hartenberg transforms) lets the tests check this.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import mujoco
import numpy as np

from drlr import DrlrError

CABINET_XML = Path(__file__).parent / "assets" / "cabinet.xml"

ARM_JOINTS = tuple(f"robot:panda0_joint{i}" for i in range(1, 8))
FINGER_JOINTS = ("robot:panda0_finger_joint1", "robot:panda0_finger_joint2")
ROBOT_JOINTS = ARM_JOINTS + FINGER_JOINTS
DRAWER_JOINT = "drawer_top_joint"
LINK7, LEFT_FINGER, RIGHT_FINGER = "panda0_link7", "panda0_leftfinger", "panda0_rightfinger"
HAND_GRASP_SITE, TCP_SITE, DRAWER_GRASP_SITE = "hand_grasp", "tcp", "drawer_grasp"

# The original (IsaacGym URDF conventions): default pose and joint limits, radians and metres.
URDF_DEFAULT_QPOS = np.array([1.157, -1.066, -0.155, -2.239, -1.841, 1.003, 0.469, 0.035, 0.035])
URDF_LOWER = np.array([-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973, 0.0, 0.0])
URDF_UPPER = np.array([2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973, 0.04, 0.04])
JOINT_OFFSET = np.array([0.0, 0.0, 0.0, 0.0, 0.0, -1.57, -0.7854, 0.0, 0.0])

DEFAULT_QPOS = URDF_DEFAULT_QPOS + JOINT_OFFSET
JOINT_LOWER = URDF_LOWER + JOINT_OFFSET
JOINT_UPPER = URDF_UPPER + JOINT_OFFSET

# Position drives of the original: stiffness 400 / damping 80 on the arm; fingers 1e6 / 1e2 in
# PhysX, too stiff for MuJoCo at 600 Hz, so 1e4 / 1e2. Effort limits are the URDF's (fingers 200).
DRIVE_KP = np.array([400.0] * 7 + [1.0e4] * 2)
DRIVE_KV = np.array([80.0] * 7 + [1.0e2] * 2)
DRIVE_FORCE = np.array([87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0, 200.0, 200.0])

ROBOT_BASE_POS = (1.0, 0.0, 0.0)
ROBOT_BASE_QUAT = (0.0, 0.0, 0.0, 1.0)  # (w, x, y, z): pi about z, facing -x

# The original's hand grasp point: the finger bodies' midpoint (0, 0, 0.1654) in the link7 frame,
# plus the original's (0, 0.04, 0) offset in that frame; orientation that of the finger bodies.
HAND_GRASP_LOCAL = (0.0, 0.04, 0.1654)
# The tool centre point the scripted expert steers: between the finger pads, 0.07 m along the
# fingers (this model's fingers are 1.75x longer than the URDF's).
TCP_LOCAL = (0.0, 0.0, 0.1654 + 0.07)
FINGER_QUAT = (0.92388, 0.0, 0.0, -0.382683)  # -pi/4 about z, as the hand and finger bodies

ROBOT_CONTYPE, ROBOT_CONAFFINITY = 1, 2


def franka_assets_dir() -> Path:
    """The Franka MJCF folder inside the installed gymnasium-robotics package."""
    spec = importlib.util.find_spec("gymnasium_robotics")
    if spec is None or spec.origin is None:
        raise DrlrError(
            "gymnasium-robotics is not installed: pip install 'gymnasium-robotics>=1.4'"
        )
    path = Path(spec.origin).parent / "envs" / "assets" / "kitchen_franka" / "franka_assets"
    if not (path / "chain.xml").is_file():
        raise DrlrError(f"no Franka MJCF at {path}: reinstall gymnasium-robotics (>=1.4)")
    return path


def franka_spec() -> mujoco.MjSpec:
    """The Panda arm and hand (no actuators), with absolute mesh paths."""
    root = franka_assets_dir()
    xml = (
        f'<mujoco model="panda"><include file="{root / "assets.xml"}"/>'
        f'<worldbody><include file="{root / "chain.xml"}"/></worldbody></mujoco>'
    )
    spec = mujoco.MjSpec.from_string(xml)
    spec.compiler.degree = False  # radians, explicitly
    for mesh in spec.meshes:  # includes resolve files against their own folder, not meshdir
        mesh.file = str(root / "meshes" / Path(mesh.file).relative_to(root))
    _configure_robot(spec)
    return spec


def _configure_robot(spec: mujoco.MjSpec) -> None:
    """Limits, drives, gravity compensation, collision bits and grasp sites of the original."""
    for i, name in enumerate(ROBOT_JOINTS):
        joint = spec.joint(name)
        joint.range = [JOINT_LOWER[i], JOINT_UPPER[i]]
        joint.damping = 0.0  # the drive's damping replaces the MJCF's passive damping
        joint.armature = 0.1 if i < 7 else 0.01
        spec.add_actuator(
            name=name.split(":")[1],
            target=name,
            trntype=mujoco.mjtTrn.mjTRN_JOINT,
            gaintype=mujoco.mjtGain.mjGAIN_FIXED,
            biastype=mujoco.mjtBias.mjBIAS_AFFINE,
            gainprm=[DRIVE_KP[i]] + [0.0] * 9,
            biasprm=[0.0, -DRIVE_KP[i], -DRIVE_KV[i]] + [0.0] * 7,
            forcerange=[-DRIVE_FORCE[i], DRIVE_FORCE[i]],
            forcelimited=mujoco.mjtLimited.mjLIMITED_TRUE,
            ctrlrange=[JOINT_LOWER[i], JOINT_UPPER[i]],
            ctrllimited=mujoco.mjtLimited.mjLIMITED_TRUE,
        )
    for body in spec.bodies:
        if body.name.startswith("panda0_"):
            body.gravcomp = 1.0  # IsaacGym: disable_gravity on the arm
    for geom in spec.geoms:
        if geom.contype or geom.conaffinity:
            geom.contype, geom.conaffinity = ROBOT_CONTYPE, ROBOT_CONAFFINITY
    link7 = spec.body(LINK7)
    link7.add_site(name=HAND_GRASP_SITE, pos=HAND_GRASP_LOCAL, quat=FINGER_QUAT, size=[0.005] * 3)
    link7.add_site(name=TCP_SITE, pos=TCP_LOCAL, quat=FINGER_QUAT, size=[0.005] * 3)


def scene_spec() -> mujoco.MjSpec:
    """The cabinet scene with the robot attached at the original's base pose."""
    scene = mujoco.MjSpec.from_file(str(CABINET_XML))
    scene.compiler.degree = False
    frame = scene.worldbody.add_frame(pos=ROBOT_BASE_POS, quat=ROBOT_BASE_QUAT)
    scene.attach(franka_spec(), prefix="", frame=frame)
    return scene


def build_model(width: int = 84, height: int = 84) -> mujoco.MjModel:
    """Compile the scene with an offscreen buffer of exactly ``width`` x ``height`` pixels."""
    spec = scene_spec()
    spec.visual.global_.offwidth, spec.visual.global_.offheight = int(width), int(height)
    return spec.compile()


def _dh(a: float, d: float, alpha: float, theta: float) -> np.ndarray:
    """Craig's modified Denavit-Hartenberg transform RotX(alpha) TransX(a) RotZ(theta) TransZ(d)."""
    ca, sa, ct, st = np.cos(alpha), np.sin(alpha), np.cos(theta), np.sin(theta)
    return np.array(
        [
            [ct, -st, 0.0, a],
            [st * ca, ct * ca, -sa, -d * sa],
            [st * sa, ct * sa, ca, d * ca],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


# Franka Panda URDF joint origins as modified DH parameters (a_{i-1}, d_i, alpha_{i-1}).
_FRANKA_DH = (
    (0.0, 0.333, 0.0),
    (0.0, 0.0, -np.pi / 2),
    (0.0, 0.316, np.pi / 2),
    (0.0825, 0.0, np.pi / 2),
    (-0.0825, 0.384, -np.pi / 2),
    (0.0, 0.0, np.pi / 2),
    (0.088, 0.0, np.pi / 2),
)


def urdf_link7_pose(q_urdf: np.ndarray) -> np.ndarray:
    """4x4 pose of the URDF's panda_link7 in the robot base frame for URDF joint angles."""
    pose = np.eye(4)
    for (a, d, alpha), theta in zip(_FRANKA_DH, q_urdf[:7], strict=True):
        pose = pose @ _dh(a, d, alpha, theta)
    return pose
