"""Embodiments: state -> joint configuration, hand models, frame conventions, keypoints, wrist poses and the units
of each native dimension — everything embodiment-specific (docs/design.md §7, App. A-b).

    >>> from gala_exp import embodiments
    >>> emb = embodiments.get("gr1_fourier")
    >>> clouds = emb.point_cloud(state)          # {"left": (B, 1024, 3), "right": (B, 1024, 3)}, canonical frame

Shipped: ``human_hand``, ``robotiq_2f85``, ``panda_gripper``, ``gr1_fourier``, ``inspire``, ``xhand`` (needs a
user-supplied URDF, see :mod:`gala_exp.embodiments.xhand`). Importing this package registers the OmegaConf resolver
``${gala:embodiments}`` / ``${gala:num_embodiments}`` the data configs read the id vocabulary through.
"""

from gala_exp.embodiments.registry import (
    KINDS,
    NATIVE_UNITS,
    SIDES,
    Embodiment,
    get,
    names,
    register,
    register_config_resolver,
    unregister,
    vocabulary,
)

register_config_resolver()

__all__ = ["KINDS", "NATIVE_UNITS", "SIDES", "Embodiment", "get", "names", "register", "register_config_resolver",
           "unregister", "vocabulary"]
