"""Robot hands in the canonical frame agree with the human hand of the same side (docs/design.md §3).

The human reference is the procedural hand of the mini corpus, canonicalised by eq. 16 (``hand.palm_frame``) from
its own keypoints. For each hand, in canonical coordinates:

* finger direction: root/wrist -> centroid of the five fingertips at the open pose;
* palm normal: the way the four fingers curl, i.e. the displacement of their tips from the open to the closed pose,
  with its component along the finger direction removed;
* thumb side: the thumb tip's x (the thumb side is +x on both sides).

Robot fingertips are the model's leaf links (read from the MJCF body tree), closed = every joint at its upper limit.
Grippers are compared on the finger (approach) direction only.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import numpy as np
import pytest
import torch

from gala_exp import embodiments
from gala_exp.geometry.hand import FINGERTIP_INDICES, canonicalize

TOL_DEG = 25.0
FINGER_TIPS = (8, 12, 16, 20)  # index, middle, ring, pinky tips (OpenPose)
THUMB_TIP = 4


def angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    c = float(np.dot(a, b) / (np.linalg.norm(a) * np.linalg.norm(b)))
    return math.degrees(math.acos(max(-1.0, min(1.0, c))))


def _perp(d: np.ndarray, y: np.ndarray) -> np.ndarray:
    y = y / np.linalg.norm(y)
    return d - np.dot(d, y) * y


def human_directions(side: str) -> dict[str, np.ndarray]:
    from gala_exp.embodiments.procedural_hand import ProceduralHand

    hand = ProceduralHand(side)
    kp = {p: torch.as_tensor(hand.keypoints(hand.pose(p)), dtype=torch.float64) for p in ("open", "fist")}
    # canonical frame of the open hand (eq. 16), the fist expressed in the same frame (the wrist does not move)
    can = {p: canonicalize(k[None], kp["open"][None])[0].numpy() for p, k in kp.items()}
    fingers = can["open"][list(FINGERTIP_INDICES)].mean(0)
    curl = can["fist"][list(FINGER_TIPS)].mean(0) - can["open"][list(FINGER_TIPS)].mean(0)
    return {"fingers": fingers, "normal": _perp(curl, fingers), "thumb": can["open"][THUMB_TIP]}


def _leaf_links(ee, model_file) -> list[str]:
    """Links with no other link below them in the MJCF's body tree (read straight from the robosuite file)."""
    parent = {}
    for body in ET.parse(model_file).getroot().iter("body"):
        for child in body.findall("body"):
            parent[child.get("name")] = body.get("name")

    def ancestors(n):
        out = set()
        while n in parent:
            n = parent[n]
            out.add(n)
        return out

    return [l for l in ee.link_names if not any(l in ancestors(o) for o in ee.link_names if o != l)]


def robot_directions(name: str, side: str) -> dict[str, np.ndarray]:
    from gala_exp.embodiments import fourier, inspire
    from gala_exp.embodiments.registry import robosuite_gripper_file

    emb = embodiments.get(name)
    ee = emb.end_effector(side).to(dtype=torch.float64)
    R = emb.canonical_rotation[side].double()
    files = {"gr1_fourier": fourier.MODEL_FILES, "inspire": inspire.MODEL_FILES}[name]
    tips = _leaf_links(ee, robosuite_gripper_file(files[side]))
    thumb = [t for t in tips if "thumb" in t.lower()]
    others = [t for t in tips if "thumb" not in t.lower()]
    assert len(thumb) == 1 and len(others) == 4, tips

    def centroids(q):
        T = ee.link_transforms(q[None])[0][ee.bank_links]
        pts = ((T[:, :3, :3] @ ee.bank_points[:, :, None]).squeeze(-1) + T[:, :3, 3]) @ R.T
        return {t: pts[ee.bank_links == ee.link_names.index(t)].mean(0).numpy() for t in tips}

    open_, closed = centroids(ee.joint_limits[:, 0]), centroids(ee.joint_limits[:, 1])
    fingers = np.mean([open_[t] for t in tips], axis=0)
    curl = np.mean([closed[t] for t in others], axis=0) - np.mean([open_[t] for t in others], axis=0)
    return {"fingers": fingers, "normal": _perp(curl, fingers), "thumb": open_[thumb[0]]}


@pytest.mark.parametrize("name,side", [("gr1_fourier", "left"), ("gr1_fourier", "right"), ("inspire", "left"),
                                       ("inspire", "right")])
def test_dexterous_hand_matches_the_human_hand(name, side):
    human = human_directions(side)
    robot = robot_directions(name, side)
    assert angle_deg(robot["fingers"], human["fingers"]) < TOL_DEG
    assert angle_deg(robot["normal"], human["normal"]) < TOL_DEG
    assert robot["thumb"][0] > 0 and human["thumb"][0] > 0  # thumb side +x on both sides
    # eq. 16 as written: the palm faces +z on a right hand and -z on a left hand, robot and human alike
    sign = 1.0 if side == "right" else -1.0
    assert sign * robot["normal"][2] > 0 and sign * human["normal"][2] > 0
    assert robot["fingers"][1] > 0.05  # fingers along +y, metres


@pytest.mark.parametrize("name", ["robotiq_2f85", "panda_gripper"])
def test_gripper_finger_direction_matches_the_human_hand(name):
    from gala_exp.embodiments import panda, robotiq

    mod = {"robotiq_2f85": robotiq, "panda_gripper": panda}[name]
    emb = embodiments.get(name)
    ee = emb.end_effector("right").to(dtype=torch.float64)
    q_open = torch.tensor(getattr(mod, "OPEN_Q", [0.0] * ee.num_joints), dtype=torch.float64)
    T = ee.link_transforms(q_open[None])[0][ee.bank_links]
    pts = ((T[:, :3, :3] @ ee.bank_points[:, :, None]).squeeze(-1) + T[:, :3, 3]) @ emb.canonical_rotation[
        "right"].double().T
    jaw_ids = [ee.link_names.index(n) for n in (*mod.LEFT_JAW, *mod.RIGHT_JAW)]
    jaws = pts[torch.isin(ee.bank_links, torch.tensor(jaw_ids))].mean(0).numpy()
    assert angle_deg(jaws, human_directions("right")["fingers"]) < TOL_DEG
    left = pts[torch.isin(ee.bank_links, torch.tensor(jaw_ids[:len(mod.LEFT_JAW)]))].mean(0).numpy()
    assert left[0] > 0.005  # robosuite's left jaw on the thumb side (+x)


@pytest.mark.parametrize("name", ["robotiq_2f85", "panda_gripper"])
def test_gripper_rotation_constant_matches_the_geometry(name):
    """The hard-coded gripper rotation equals the one measured on the model (approach and jaw axis)."""
    from gala_exp.embodiments import panda, robotiq
    from gala_exp.embodiments.registry import gripper_rotation

    mod = {"robotiq_2f85": robotiq, "panda_gripper": panda}[name]
    ee = embodiments.get(name).end_effector("right")
    measured = gripper_rotation(ee, mod.LEFT_JAW, mod.RIGHT_JAW, q=getattr(mod, "OPEN_Q", None))
    const = torch.tensor(mod.CANONICAL_ROTATION, dtype=torch.float64)
    # angle of the relative rotation
    cos = (torch.trace(measured @ const.T) - 1) / 2
    assert math.degrees(math.acos(float(cos.clamp(-1, 1)))) < 3.0
