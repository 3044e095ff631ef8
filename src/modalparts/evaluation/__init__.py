"""Segmentations measured: the Princeton benchmark's measures (Chen et al. 2009) and the
``python -m modalparts.evaluation.evaluate`` command that scores label files against references."""
