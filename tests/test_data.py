"""End-to-end on real meshes from ../shared/data (skipped when it is absent)."""

import numpy as np

from modalparts import decompose, load


def one_minus_rand(a, b):
    _, ia = np.unique(a, return_inverse=True)
    _, ib = np.unique(b, return_inverse=True)
    M = np.zeros((ia.max() + 1, ib.max() + 1))
    np.add.at(M, (ia, ib), 1)
    n = len(a)
    s2 = lambda x: (x * (x - 1) / 2).sum()  # noqa: E731
    tot = n * (n - 1) / 2
    return 1 - (tot + 2 * s2(M) - s2(M.sum(1)) - s2(M.sum(0))) / tot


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
