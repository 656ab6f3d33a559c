"""The human hand: ``human_hand`` (EgoDex, HOI4D, V2R-Human).

No joint state and no end effector: each frame's cloud comes from the hand reconstruction (a MANO mesh from WiLoR,
or the mini corpus's procedural hand) by App. A-a: centre at the wrist, rotate into the palm frame of eq. 16, apply
the fixed axis convention, then sample N points with faces chosen in proportion to their area.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from gala_exp.batch import SIDES
from gala_exp.embodiments.registry import Embodiment

__all__ = ["FACTORIES", "HumanHandEmbodiment", "make", "point_cloud_from_mesh"]


def point_cloud_from_mesh(vertices: torch.Tensor, faces: torch.Tensor, keypoints: torch.Tensor, n: int = 1024,
                          generator: torch.Generator | None = None, *,
                          convention: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
    """Canonical hand cloud from a reconstructed mesh (App. A-a, A-c).

    Args:
        vertices: (B, V, 3) float, mesh vertices in any common frame (e.g. camera), metres.
        faces: (F, 3) integer, one topology for the batch.
        keypoints: (B, 21, 3) float, OpenPose order, same frame as ``vertices``.
        n: points per cloud.
        generator: optional ``torch.Generator`` on the vertices' device.
        convention: (3, 3) axis convention (default ``hand.AXIS_CONVENTION``).

    Returns:
        cloud: (B, n, 3) in the canonical frame, vertices' dtype; all zeros where invalid.
        valid: (B,) bool: the palm frame is well defined and every vertex is finite.
    """
    from gala_exp.geometry.hand import AXIS_CONVENTION, canonicalize
    from gala_exp.geometry.mesh_sampling import sample_surface

    if not isinstance(vertices, torch.Tensor) or vertices.ndim != 3 or vertices.shape[-1] != 3:
        raise ValueError(f"vertices must have shape (B, V, 3), got {getattr(vertices, 'shape', vertices)!r}")
    if not isinstance(keypoints, torch.Tensor) or keypoints.shape != (vertices.shape[0], 21, 3):
        raise ValueError(f"keypoints must have shape (B, 21, 3) = ({vertices.shape[0]}, 21, 3), got "
                         f"{tuple(getattr(keypoints, 'shape', ()))}")
    C = AXIS_CONVENTION if convention is None else convention
    local, valid = canonicalize(vertices, keypoints, C, return_valid=True)
    cloud = sample_surface(local, faces, n, generator)
    # canonicalize already zeroes invalid hands (and a zero mesh samples to zeros); this keeps that explicit.
    cloud = torch.where(valid[:, None, None], cloud, torch.zeros_like(cloud))
    return cloud, valid


@dataclass(eq=False, repr=False)
class HumanHandEmbodiment(Embodiment):
    """``human_hand``: clouds from meshes (:meth:`point_cloud_from_mesh`), not from a state."""

    def point_cloud_from_mesh(self, vertices, faces, keypoints, n: int = 1024, generator=None, *, convention=None):
        """See :func:`point_cloud_from_mesh`."""
        return point_cloud_from_mesh(vertices, faces, keypoints, n, generator, convention=convention)

    def state_to_joints(self, state):
        raise ValueError("human_hand has no joint state; its clouds come from hand meshes: use "
                         "point_cloud_from_mesh(vertices, faces, keypoints)")

    native = state_to_joints

    def point_cloud(self, state, generator=None, *, convention=None):
        raise ValueError("human_hand has no joint state; its clouds come from hand meshes: use "
                         "point_cloud_from_mesh(vertices, faces, keypoints)")


def make() -> Embodiment:
    return HumanHandEmbodiment(
        name="human_hand", kind="human", sides=SIDES, state_dims=(), native_dim=0,
        state_layout="none: human hands have no joint state; clouds come from reconstructed meshes",
        models={"left": "hand reconstruction (MANO mesh)", "right": "hand reconstruction (MANO mesh)"},
    )


FACTORIES = (make,)
