"""End-to-end on real meshes from ../shared/data (skipped when it is absent)."""

import numpy as np

from modalparts import decompose, load
from modalparts.evaluation.metrics import rand_distance as one_minus_rand


def test_psb_octopus_matches_humans(data_dir):
    shape = load(data_dir / "psb-dev" / "off" / "121.off")
    dec = decompose(shape)
    assert dec.face_labels.shape == (len(shape.faces),)
    segs = sorted((data_dir / "psb-dev" / "seg" / "121").glob("*.seg"))
    score = np.mean([one_minus_rand(dec.face_labels, np.loadtxt(s, dtype=int)) for s in segs])
    assert score < 0.2
    assert dec.n_parts >= 5


def test_scan_sized_mesh_is_subsampled(data_dir):
    shape = load(data_dir / "meshes" / "horse-48k.ply")
    dec = decompose(shape, n_modes=40, n_parts=6, max_points=5000)
    assert dec.prepared.subsampled and len(dec.prepared.points) <= 5000
    assert dec.labels.shape == (len(shape.points),)
    assert np.bincount(dec.labels).min() > 0
