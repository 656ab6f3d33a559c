"""Pure-tensor geometry of App. A: hand canonicalisation (eq. 15-16), area-weighted mesh sampling, resampling,
pair-consistent augmentation (Table VI) and the masked Chamfer distance. No I/O, no dataset or model code; every
function is batched, device- and dtype-agnostic."""

from gala_exp.geometry.augment import PairAugment
from gala_exp.geometry.chamfer import chamfer_distance, nearest_neighbors
from gala_exp.geometry.hand import (
    AXIS_CONVENTION,
    FINGERTIP_INDICES,
    MANO_KEYPOINT_NAMES,
    MANO_TIP_VERTEX_IDS,
    MANO_TO_OPENPOSE,
    MCP_INDICES,
    OPENPOSE_KEYPOINT_NAMES,
    WRIST,
    canonicalize,
    mano_to_openpose,
    palm_frame,
)
from gala_exp.geometry.mesh_sampling import resample, sample_surface, triangle_areas
from gala_exp.geometry.rotations import euler_xyz_to_matrix

__all__ = [
    "AXIS_CONVENTION",
    "FINGERTIP_INDICES",
    "MANO_KEYPOINT_NAMES",
    "MANO_TIP_VERTEX_IDS",
    "MANO_TO_OPENPOSE",
    "MCP_INDICES",
    "OPENPOSE_KEYPOINT_NAMES",
    "PairAugment",
    "WRIST",
    "canonicalize",
    "chamfer_distance",
    "euler_xyz_to_matrix",
    "mano_to_openpose",
    "nearest_neighbors",
    "palm_frame",
    "resample",
    "sample_surface",
    "triangle_areas",
]
