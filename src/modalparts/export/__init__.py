"""Writers, one module per format."""

from .json import write_summary
from .ply import part_colors, write_ply
from .seg import write_labels, write_seg

__all__ = ["write_labels", "write_seg", "write_ply", "part_colors", "write_summary"]
