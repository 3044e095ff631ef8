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


def test_the_cow_rig_swings_its_front_legs_from_the_shoulders(data_dir):
    """Issue 20: the artist's cow poses 2 and 3 swing a front leg from the shoulder, which the
    chest's part holds (its cut is at the knee). Fitted by our rig's LBS, both came out 3.1% and
    3.5% of the diagonal off while the rig had only the roots that thickness grows; the chest's
    own split gives the upper front legs roots of their own."""
    from modalparts.rigging.skinning import fit_skinned_transforms, pose_vertices

    folder = data_dir / "rigs" / "cow"
    shape = load(folder / "cow.obj")
    dec = decompose(shape)
    w = np.asarray(dec.skin_weights, np.float64)
    diag = np.linalg.norm(np.ptp(shape.points, axis=0))
    for k in (2, 3):
        posed = load(folder / "poses" / f"cow-{k}.obj").points
        T = fit_skinned_transforms(shape.points, posed, w)
        error = np.linalg.norm(pose_vertices(shape.points, w, T) - posed, axis=1) / diag
        assert error.max() < 0.03, (k, error.max())
