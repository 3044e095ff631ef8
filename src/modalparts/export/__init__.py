"""Writers, one module per format."""

from .json import write_summary
from .ply import adjacent_parts, part_colors, write_ply
from .seg import write_labels, write_seg

__all__ = ["write_labels", "write_seg", "write_ply", "part_colors", "adjacent_parts", "write_summary"]
