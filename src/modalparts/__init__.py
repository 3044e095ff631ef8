"""modalparts: decompose a deformable shape into near-rigid parts by modal
analysis (Huang, Wicke, Adams, Guibas, Eurographics 2009)."""

__version__ = "0.1.0"

from .analysis.articulation import articulation, weighted_rigidity
from .analysis.energy import arap_energy, arap_hessian, arap_operators, local_rigidity
from .analysis.modes import Modes, compute_modes
from .analysis.neighborhood import neighborhood
from .analysis.rigid_fit import fit_data, fit_parts, local_errors
from .batch import batch
from .errors import InputError, ModalPartsError, SolverError
from .evaluation.metrics import rand_distance
from .pipeline import decompose, refine_saved_part, rig
from .result import Decomposition
from .rigging.skeleton import Skeleton, skeleton
from .rigging.skinning import bone_transforms, fit_bone_transforms, pose_vertices
from .rigging.weights import association_weights
from .segmentation.boundary import kernels_and_supports, optimize_boundaries, patch_groups
from .segmentation.clustering import Clustering, cluster
from .segmentation.hierarchy import hierarchical_refinement, refine_part
from .segmentation.local_modes import local_fields, part_forms
from .shape import Shape, load, prepare

__all__ = [
    "__version__",
    "Shape",
    "load",
    "prepare",
    "neighborhood",
    "arap_operators",
    "arap_hessian",
    "arap_energy",
    "local_rigidity",
    "Modes",
    "compute_modes",
    "articulation",
    "weighted_rigidity",
    "fit_data",
    "fit_parts",
    "local_errors",
    "Clustering",
    "cluster",
    "part_forms",
    "local_fields",
    "kernels_and_supports",
    "patch_groups",
    "optimize_boundaries",
    "refine_part",
    "hierarchical_refinement",
    "association_weights",
    "Skeleton",
    "skeleton",
    "bone_transforms",
    "pose_vertices",
    "fit_bone_transforms",
    "rand_distance",
    "Decomposition",
    "decompose",
    "batch",
    "refine_saved_part",
    "rig",
    "ModalPartsError",
    "InputError",
    "SolverError",
]
