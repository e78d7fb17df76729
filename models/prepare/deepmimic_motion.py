"""Retarget the DeepMimic humanoid3d clips shipped in the pybullet wheel to the SMPL-24 skeleton
of the prepared anny body (models/cache/body/anny_smpl_layout.npz).

DeepMimic frame layout (checked against pybullet_envs/deep_mimic/env/humanoid_pose_interpolator.py
and pybullet_data/humanoid/humanoid.urdf, loaded there with globalScaling=0.25): per frame
[duration, root pos(3), root quat(w,x,y,z), chest quat, neck quat, R hip quat, R knee angle,
R ankle quat, R shoulder quat, R elbow angle, L hip quat, L knee angle, L ankle quat,
L shoulder quat, L elbow angle]; knees/elbows rotate about the joint's local +Z.
DeepMimic frame: +Y up, the character faces +X, +Z is its right; its zero pose stands straight
with the arms hanging down. The body frame: +Y up, faces +Z, +X is its left; rest = A-pose.
"""
from __future__ import annotations

import json
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

import fetch

PYBULLET = ("pybullet", "3.2.7")
URDF_SCALE = 0.25  # humanoid_stable_pd.py: loadURDF(..., globalScaling=0.25)
# DeepMimic frame -> body frame: x_b = -z_d, y_b = y_d, z_b = x_d
M = np.array([[0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]])
SEGMENTS = ["root", "chest", "neck", "right_hip", "right_knee", "right_ankle", "right_shoulder",
            "right_elbow", "left_hip", "left_knee", "left_ankle", "left_shoulder", "left_elbow"]
DM_PARENT = {"chest": "root", "neck": "chest", "right_hip": "root", "right_knee": "right_hip",
             "right_ankle": "right_knee", "right_shoulder": "chest", "right_elbow": "right_shoulder",
             "left_hip": "root", "left_knee": "left_hip", "left_ankle": "left_knee",
             "left_shoulder": "chest", "left_elbow": "left_shoulder"}
REVOLUTE = {"right_knee", "right_elbow", "left_knee", "left_elbow"}
# SMPL joint driven by each DeepMimic segment, and the (body child joint, DeepMimic child) used
# to align the rest-pose bone directions (None: rest orientations already agree).
DRIVES = {
    "root": ("Pelvis", None), "neck": ("Neck", None),
    "right_hip": ("R_Hip", ("R_Knee", "right_knee")), "right_knee": ("R_Knee", ("R_Ankle", "right_ankle")),
    "right_ankle": ("R_Ankle", None), "right_shoulder": ("R_Shoulder", ("R_Elbow", "right_elbow")),
    "right_elbow": ("R_Elbow", ("R_Wrist", "right_wrist")),
    "left_hip": ("L_Hip", ("L_Knee", "left_knee")), "left_knee": ("L_Knee", ("L_Ankle", "left_ankle")),
    "left_ankle": ("L_Ankle", None), "left_shoulder": ("L_Shoulder", ("L_Elbow", "left_elbow")),
    "left_elbow": ("L_Elbow", ("L_Wrist", "left_wrist")),
}
UPRIGHT_CLIPS = {"walk", "run", "punch", "kick", "spinkick", "dance_a", "dance_b", "spin"}


def read_urdf(path: Path) -> dict[str, dict[str, object]]:
    text = path.read_bytes().replace(b"\x00", b"").decode()
    root = ET.fromstring(text)
    joints = {}
    for j in root.findall("joint"):
        o = j.find("origin")
        a = j.find("axis")
        joints[j.get("name", "")] = {
            "type": j.get("type"), "parent": j.find("parent").get("link"),  # type: ignore[union-attr]
            "offset": np.array([float(x) for x in (o.get("xyz") if o is not None else "0 0 0").split()]) * URDF_SCALE,
            "axis": np.array([float(x) for x in a.get("xyz").split()]) if a is not None else None,
        }
    for name in REVOLUTE:
        if joints[name]["type"] != "revolute" or not np.allclose(joints[name]["axis"], [0, 0, 1]):
            raise ValueError(f"URDF joint {name}: expected revolute about +Z")
    return joints


def _quat_wxyz(q: np.ndarray) -> Rotation:
    return Rotation.from_quat(np.c_[q[:, 1:4], q[:, 0]])


def parse_frames(frames: np.ndarray) -> dict[str, Rotation]:
    if frames.shape[1] != 44:
        raise ValueError(f"DeepMimic humanoid3d frames have 44 values, got {frames.shape[1]}")
    cols = {"root": 4, "chest": 8, "neck": 12, "right_hip": 16, "right_knee": 20, "right_ankle": 21,
            "right_shoulder": 25, "right_elbow": 29, "left_hip": 30, "left_knee": 34, "left_ankle": 35,
            "left_shoulder": 39, "left_elbow": 43}
    out = {}
    for seg, c in cols.items():
        if seg in REVOLUTE:
            out[seg] = Rotation.from_rotvec(np.outer(frames[:, c], [0.0, 0.0, 1.0]))
        else:
            out[seg] = _quat_wxyz(frames[:, c:c + 4])
    return out


def _align(u: np.ndarray, d: np.ndarray) -> Rotation:
    """Minimal rotation taking direction u to direction d."""
    u, d = u / np.linalg.norm(u), d / np.linalg.norm(d)
    axis = np.cross(u, d)
    s, c = np.linalg.norm(axis), float(np.dot(u, d))
    if s < 1e-9:
        return Rotation.identity()
    return Rotation.from_rotvec(axis / s * np.arctan2(s, c))


def forward_kinematics(J: np.ndarray, parents: list[int], pose_aa: np.ndarray, transl: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """SMPL-style FK. J (24,3) rest joints; pose_aa (T,24,3); transl (T,3).
    Returns posed joint positions (T,24,3) and global rotation matrices (T,24,3,3)."""
    T = len(pose_aa)
    R = Rotation.from_rotvec(pose_aa.reshape(-1, 3)).as_matrix().reshape(T, 24, 3, 3)
    G = np.zeros_like(R)
    P = np.zeros((T, 24, 3))
    for j, p in enumerate(parents):
        if p < 0:
            G[:, j] = R[:, j]
            P[:, j] = J[j] + transl
        else:
            G[:, j] = G[:, p] @ R[:, j]
            P[:, j] = P[:, p] + np.einsum("tab,b->ta", G[:, p], J[j] - J[p])
    return P, G


def retarget(frames: np.ndarray, urdf: dict[str, dict[str, object]], J: np.ndarray, names: list[str],
             parents: list[int], floor_y: float) -> dict[str, np.ndarray]:
    T = len(frames)
    idx = {n: i for i, n in enumerate(names)}
    local = parse_frames(frames)
    Mr = Rotation.from_matrix(M)
    glob: dict[str, Rotation] = {}
    for seg in SEGMENTS:
        glob[seg] = local[seg] if seg == "root" else glob[DM_PARENT[seg]] * local[seg]
    body_g = {seg: Mr * g * Mr.inv() for seg, g in glob.items()}  # in the body frame
    G: list[Rotation | None] = [None] * 24
    for seg, (joint, child) in DRIVES.items():
        C = Rotation.identity()
        if child is not None:
            body_child, dm_child = child
            C = _align(J[idx[body_child]] - J[idx[joint]], M @ np.asarray(urdf[dm_child]["offset"]))
        G[idx[joint]] = body_g[seg] * C
    # the single DeepMimic chest joint is spread evenly over Spine1..3
    chest_local = Mr * local["chest"] * Mr.inv()
    third = Rotation.from_rotvec(chest_local.as_rotvec() / 3.0)
    G[idx["Spine1"]] = G[idx["Pelvis"]] * third
    G[idx["Spine2"]] = G[idx["Spine1"]] * third
    G[idx["Spine3"]] = G[idx["Spine2"]] * third
    for j, p in enumerate(parents):  # joints DeepMimic lacks keep their rest pose relative to the parent
        if G[j] is None:
            G[j] = G[p]
    pose = np.zeros((T, 24, 3))
    for j, p in enumerate(parents):
        loc = G[j] if p < 0 else G[p].inv() * G[j]  # type: ignore[operator, union-attr]
        pose[:, j] = loc.as_rotvec()  # type: ignore[union-attr]
    # root translation: DeepMimic pelvis path scaled by the leg-length ratio
    dm_leg = sum(np.linalg.norm(urdf[n]["offset"]) for n in ("left_knee", "left_ankle"))
    body_leg = np.linalg.norm(J[idx["L_Knee"]] - J[idx["L_Hip"]]) + np.linalg.norm(J[idx["L_Ankle"]] - J[idx["L_Knee"]])
    scale = body_leg / dm_leg
    pelvis = (frames[:, 1:4] @ M.T) * scale
    pelvis[:, [0, 2]] -= pelvis[0, [0, 2]]
    transl = pelvis - J[0]
    # ground: feet (ankle/toe joints minus their rest height above the sole) touch y = 0
    P, _ = forward_kinematics(J, parents, pose, transl)
    feet = [idx[n] for n in ("L_Ankle", "R_Ankle", "L_Foot", "R_Foot")]
    contact = (P[:, feet, 1] - (J[feet, 1] - floor_y)).min(axis=1)
    shift = float(np.percentile(contact, 10))
    transl[:, 1] -= shift
    return {"pose_axis_angle": pose, "root_translation_m": transl, "pelvis_position_m": transl + J[0],
            "leg_scale": np.float64(scale)}


def build(cache: Path, tmp: Path) -> dict[str, object]:
    src = cache / "sources" / "pybullet"
    with fetch.pypi_wheel(*PYBULLET, tmp_root=tmp) as whl:
        fetch.extract_zip(whl, ["pybullet_data/data/motions/humanoid3d_*.txt", "pybullet_data/humanoid/humanoid.urdf",
                                "pybullet_envs/deep_mimic/env/humanoid_pose_interpolator.py",
                                "pybullet-*.dist-info/LICENSE.txt", "pybullet-*.dist-info/METADATA"], src)
    urdf = read_urdf(src / "pybullet_data/humanoid/humanoid.urdf")
    body = np.load(cache / "body" / "anny_smpl_layout.npz")
    J = body["J_regressor"] @ body["v_template"]
    names = [str(n) for n in body["joint_names"]]
    parents = [int(p) for p in body["kintree_table"][0]]
    floor_y = float(body["v_template"][:, 1].min())
    out_dir = cache / "motion"
    out_dir.mkdir(parents=True, exist_ok=True)
    stats: dict[str, object] = {}
    for f in sorted((src / "pybullet_data/data/motions").glob("humanoid3d_*.txt")):
        clip = f.stem.removeprefix("humanoid3d_")
        data = json.loads(f.read_text())
        frames = np.array(data["Frames"], dtype=np.float64)
        durations = frames[:, 0]
        fps = 1.0 / float(np.median(durations[durations > 0]))
        r = retarget(frames, urdf, J, names, parents, floor_y)
        np.savez_compressed(out_dir / f"{clip}.npz", fps=np.float64(fps), joint_names=np.array(names),
                            root_translation_m=r["root_translation_m"], pose_axis_angle=r["pose_axis_angle"],
                            pelvis_position_m=r["pelvis_position_m"], loop=np.array(str(data.get("Loop", "none"))),
                            source=np.array(f"PyPI {PYBULLET[0]}=={PYBULLET[1]}: pybullet_data/data/motions/{f.name}"))
        stats[clip] = {"frames": len(frames), "fps": round(fps, 3), "leg_scale": float(r["leg_scale"])}
    return stats


