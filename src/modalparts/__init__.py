"""modalparts: decompose a deformable shape into near-rigid parts by modal
analysis (Huang, Wicke, Adams, Guibas, Eurographics 2009)."""

__version__ = "0.1.0"

from .articulation import articulation, weighted_rigidity
from .clustering import Clustering, cluster
from .energy import arap_energy, arap_hessian, arap_operators, local_rigidity
from .errors import InputError, ModalPartsError, SolverError
from .modes import Modes, compute_modes
from .neighborhood import neighborhood
from .pipeline import decompose
from .result import Decomposition
from .rigid_fit import fit_data, fit_parts, local_errors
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
    "Decomposition",
    "decompose",
    "ModalPartsError",
    "InputError",
    "SolverError",
]
