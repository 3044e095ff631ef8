"""modalparts: decompose a deformable shape into near-rigid parts by modal
analysis (Huang, Wicke, Adams, Guibas, Eurographics 2009)."""

__version__ = "0.1.0"

from .articulation import articulation, weighted_rigidity
from .batch import batch
from .boundary import kernels_and_supports, optimize_boundaries, patch_groups
from .clustering import Clustering, cluster
from .energy import arap_energy, arap_hessian, arap_operators, local_rigidity
from .errors import InputError, ModalPartsError, SolverError
from .hierarchy import hierarchical_refinement, refine_part
from .local_modes import local_fields, part_forms
from .metrics import rand_distance
from .modes import Modes, compute_modes
from .neighborhood import neighborhood
from .pipeline import decompose, refine_saved_part, rig
from .result import Decomposition
from .rigid_fit import fit_data, fit_parts, local_errors
from .shape import Shape, load, prepare
from .skeleton import Skeleton, skeleton
from .skinning import bone_transforms, fit_bone_transforms, pose_vertices
from .weights import association_weights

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
