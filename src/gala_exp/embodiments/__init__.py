"""Embodiments: state -> joint configuration, hand models and frame conventions (DESIGN §5, App. A-b).

    >>> from gala_exp import embodiments
    >>> emb = embodiments.get("gr1_fourier")
    >>> clouds = emb.point_cloud(state)          # {"left": (B, 1024, 3), "right": (B, 1024, 3)}, canonical frame

Shipped: ``human_hand``, ``robotiq_2f85``, ``panda_gripper``, ``gr1_fourier``, ``inspire``, ``xhand`` (needs a
user-supplied URDF, see :mod:`gala_exp.embodiments.xhand`).
"""

from gala_exp.embodiments.registry import KINDS, SIDES, Embodiment, get, names, register

__all__ = ["KINDS", "SIDES", "Embodiment", "get", "names", "register"]
