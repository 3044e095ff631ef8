"""End-to-end on synthetic articulated shapes with known parts."""

import numpy as np
import pytest

from modalparts import InputError, Shape, decompose
from modalparts.analysis.modes import available_backends
from modalparts.evaluation.metrics import rand_distance
from modalparts.segmentation.merge import OVERSEGMENTS

from shapes import agreement, capsule_chain, limb_star, rigid_motion


def chain(n, **kw):
    p, f, lab = capsule_chain(n, **kw)
    return Shape(p, f), lab


@pytest.mark.parametrize("n", [3, 4, 5])
def test_capsule_chain_given_and_automatic_count(n):
    shape, lab = chain(n)
    given = decompose(shape, n_parts=n)
    assert given.n_parts == n
    assert agreement(given.labels, lab) >= 0.95
    auto = decompose(shape)
    assert auto.n_parts == n
    assert agreement(auto.labels, lab) >= 0.95


@pytest.mark.parametrize("bend, scale", [
    pytest.param(60.0, 1.0, marks=pytest.mark.xfail(strict=True, reason=(
        "count='support': the creases' second snap after the merge, in a band grown with the merged parts, "
        "moves one cut a third of a segment off its neck (agreement 0.91); see docs/DESIGN.md"))),
    (-20.0, 0.01), (10.0, 100.0)])
def test_capsule_chain_other_poses_and_sizes(bend, scale):
    p, f, lab = capsule_chain(4, bend=bend)
    dec = decompose(Shape(p * scale, f))
    assert dec.n_parts == 4
    assert agreement(dec.labels, lab) >= 0.95


@pytest.mark.parametrize("n", [
    4, pytest.param(5, marks=pytest.mark.xfail(strict=True, reason=(
        "with the creases, the merges from 16 and 18 parts split a cloud's round body in two (its estimated "
        "normals make noisy creases), and the medoid of the three starts is one of them (7 parts)")))])
def test_limb_star_point_cloud(n):
    p, lab = limb_star(n)
    # the labels cut at each limb's neck, just outside the body; the crease cuts move to where the
    # limb meets the body (agreement 0.90), so this test of the modal parts goes without them
    dec = decompose(Shape(p), creases=False)
    assert dec.n_parts == n + 1
    assert agreement(dec.labels, lab) >= 0.95
    snapped = decompose(Shape(p))
    assert snapped.n_parts == n + 1 and agreement(snapped.labels, lab) >= 0.85


def test_invariant_to_rigid_motion_and_scale():
    shape, lab = chain(3)
    ref = decompose(shape, n_parts=3)
    moved = decompose(Shape(rigid_motion(shape.points, scale=7.5), shape.faces), n_parts=3)
    assert agreement(moved.labels, ref.labels) >= 0.99
    assert np.allclose(moved.articulation, ref.articulation, rtol=1e-3)


def test_boundary_optimization_keeps_a_valid_partition():
    shape, lab = chain(4)
    dec = decompose(shape, n_parts=4, refine=True)
    assert "boundary" in dec.timings and dec.boundary["groups"] is not None
    assert set(np.unique(dec.labels)) == set(range(4))
    assert agreement(dec.labels, lab) >= 0.95


def test_result_contents_and_determinism():
    shape, _ = chain(3)
    a = decompose(shape, n_parts=3, n_modes=30, rng=3)
    b = decompose(shape, n_parts=3, n_modes=30, rng=3)
    assert np.array_equal(a.labels, b.labels)
    assert a.labels.shape == (len(shape.points),) and a.face_labels.shape == (len(shape.faces),)
    assert a.modes.n_modes == 30 and a.articulation[:a.parameters["cluster_modes"]].min() == 1.0
    assert set(a.timings) >= {"modes", "clustering", "total"}
    assert a.error_curve["counts"][-1] == OVERSEGMENTS[0]  # a given count: the merge's one start
    # every part is connected on the mesh
    from scipy.sparse.csgraph import connected_components

    from modalparts import neighborhood
    from modalparts.pipeline import _lengths  # noqa: F401

    W = neighborhood(a.prepared.points, a.prepared.faces)
    for j in range(a.n_parts):
        m = a.point_labels == j
        assert connected_components(W[m][:, m], directed=False)[0] == 1


def test_the_clustering_is_redone_when_the_lowest_modes_change_with_the_others(monkeypatch, caplog):
    """The clustering runs on the lowest modes while the others are solved; were a lowest one
    missed by the first solve (it then sorts in among them), the parts come from all the modes
    as if solved at once. Simulated: the first solve's lowest field handed out negated."""
    import dataclasses
    import logging

    from modalparts import pipeline

    shape, _ = chain(3)
    plain = decompose(shape, n_modes=30, rigging=False)
    real = pipeline.lowest_first

    def flipped(*args, **kw):
        low, rest = real(*args, **kw)
        V = low.vectors.copy()
        V[:, 0] *= -1.0
        return dataclasses.replace(low, vectors=V), rest

    monkeypatch.setattr(pipeline, "lowest_first", flipped)
    with caplog.at_level(logging.INFO, logger="modalparts"):
        again = decompose(shape, n_modes=30, rigging=False)
    assert "clustering again" in caplog.text
    assert np.array_equal(again.labels, plain.labels)
    assert np.array_equal(again.modes.vectors[:, 0], plain.modes.vectors[:, 0])


def test_point_cloud_and_subsampled_inputs_label_every_point():
    shape, lab = chain(3)
    cloud = decompose(Shape(shape.points), n_parts=3, n_modes=40)
    assert cloud.labels.shape == (len(shape.points),) and cloud.face_labels is None
    sub = decompose(shape, n_parts=3, n_modes=40, max_points=800)
    assert sub.prepared.subsampled and sub.labels.shape == (len(shape.points),)
    assert agreement(sub.labels, lab) >= 0.9


def test_bad_parameters():
    shape, _ = chain(2)
    with pytest.raises(InputError, match="n_parts"):
        decompose(shape, n_parts=0)
    with pytest.raises(InputError, match="neighborhood"):
        decompose(shape, neighborhood_kind="cube")
    with pytest.raises(InputError, match="n_modes"):
        decompose(shape, n_modes=-3)
    with pytest.raises(InputError, match="max_parts"):
        decompose(shape, max_parts=1)


def test_disconnected_pieces_get_their_own_parts():
    p1, f1, l1 = capsule_chain(2)
    p2, f2, l2 = capsule_chain(3)
    p = np.vstack([p1, p2 + [0.0, 6.0, 0.0]])
    f = np.vstack([f1, f2 + len(p1)])
    truth = np.concatenate([l1, l2 + 2])
    # a count given is shared by area, each piece analysed alone (in one analysis, with 6 zero modes
    # per piece, 40 pieces did not end)
    dec = decompose(Shape(p, f), n_parts=5)
    assert dec.n_parts == 5 and [d.n_parts for d in dec.pieces] == [3, 2]
    assert agreement(dec.labels, truth) >= 0.95
    # with the automatic count, each piece gets the parts, weights and bones it gets alone
    auto = decompose(Shape(p, f))
    first = set(np.unique(auto.labels[: len(p1)]))
    assert first and not first & set(np.unique(auto.labels[len(p1) :]))
    assert len(auto.pieces) == 2 and auto.n_parts == sum(d.n_parts for d in auto.pieces)
    alone_shapes = (Shape(p1, f1), Shape(p2 + [0.0, 6.0, 0.0], f2))
    sk = auto.skeleton
    for piece, one in zip((slice(0, len(p1)), slice(len(p1), None)), alone_shapes, strict=True):
        alone = decompose(one)
        ids = np.unique(auto.labels[piece])
        joints = np.flatnonzero(np.isin(sk.part_of, ids))  # the piece's joints, in its own order
        assert np.array_equal(np.searchsorted(ids, auto.labels[piece]), alone.labels)
        assert np.array_equal(auto.skin_weights[piece][:, joints], alone.skin_weights)
        assert np.allclose(sk.heads[joints], alone.skeleton.heads)
        assert np.array_equal(sk.part_of[joints], ids[alone.skeleton.part_of])
    second_root = len(auto.pieces[0].skeleton.parents) + auto.pieces[1].skeleton.root
    assert sk.roots == (auto.pieces[0].skeleton.root, second_root)  # each piece its own root, no bone between


def test_a_cloud_of_separate_objects_gets_per_object_the_parts_it_gets_alone():
    # the pieces of a cloud's graph were one analysis, each piece's rigid motions zero modes of it:
    # 30 blobs of 150 points did not end in 120 s, and the pieces changed each other's parts
    p1, _, _ = capsule_chain(2)
    p2, _, _ = capsule_chain(3)
    p = np.vstack([p1, p2 + [0.0, 6.0, 0.0]])
    dec = decompose(Shape(p), rigging=False)
    assert len(dec.pieces) == 2 and dec.n_parts == sum(d.n_parts for d in dec.pieces)
    for piece in (slice(0, len(p1)), slice(len(p1), None)):
        alone = decompose(Shape(p[piece]), rigging=False)
        ids = np.unique(dec.labels[piece])
        assert np.array_equal(np.searchsorted(ids, dec.labels[piece]), alone.labels)
    given = decompose(Shape(p), n_parts=5, rigging=False)
    assert given.n_parts == 5 and [d.n_parts for d in given.pieces] == [3, 2]


def test_a_count_given_is_shared_by_area_but_a_plate_of_few_vertices_takes_few():
    # a ground plate of 26 vertices holds most of the area: it was given 5 of 6 parts and split into 2,
    # the chain into 1; now at most one part per 8 points, the rest to the chain
    import trimesh

    p, f, _ = capsule_chain(3)
    plate = trimesh.creation.box(extents=[20.0, 20.0, 0.1]).subdivide()
    shape = Shape(np.vstack([p, plate.vertices + [0.0, 0.0, -5.0]]), np.vstack([f, plate.faces + len(p)]))
    dec = decompose(shape, n_parts=6, rigging=False)
    assert [d.n_parts for d in dec.pieces] == [2, 3]


def test_small_separate_pieces_are_one_part_each():
    # three balls of 42 vertices, too few for an over-segmentation: one part and one joint each
    import trimesh

    ball = trimesh.creation.icosphere(subdivisions=1)
    p = np.vstack([ball.vertices + [3.0 * k, 0.0, 0.0] for k in range(3)])
    f = np.vstack([ball.faces + len(ball.vertices) * k for k in range(3)])
    dec = decompose(Shape(p, f))
    assert dec.n_parts == 3 and len(dec.pieces) == 3
    assert all(len(np.unique(dec.labels[k * 42:(k + 1) * 42])) == 1 for k in range(3))
    assert len(dec.skeleton.parents) == 3 and dec.skeleton.roots == (0, 1, 2)  # a root each


def test_a_shape_too_small_to_over_segment_is_one_part():
    # 12 points: fewer than the merge's start needs; it said "`n_parts`=14 exceeds the 12 points"
    import trimesh

    ball = trimesh.creation.icosphere(subdivisions=0)
    assert decompose(Shape(ball.vertices, ball.faces)).n_parts == 1
    assert decompose(Shape(ball.vertices)).n_parts == 1
    # a count you give is no over-segmentation of 14 ("`n_parts`=14 exceeds the 12 points", exit 2)
    assert decompose(Shape(ball.vertices * [3.0, 1.0, 1.0], ball.faces), n_parts=2).n_parts >= 1
    with pytest.raises(InputError, match="`n_parts`=13 exceeds the 12 points"):
        decompose(Shape(ball.vertices, ball.faces), n_parts=13)


def test_tiny_pieces_are_labelled_by_their_nearest_point():
    p, f, lab = capsule_chain(3)
    crumb = np.array([[0.0, 0.0, 2.0], [0.01, 0.0, 2.0], [0.0, 0.01, 2.0]])
    pp = np.vstack([p, crumb])
    ff = np.vstack([f, [[len(p), len(p) + 1, len(p) + 2]]])
    dec = decompose(Shape(pp, ff), n_parts=3)
    assert dec.labels.shape == (len(pp),)
    assert agreement(dec.labels[: len(p)], lab) >= 0.95
    assert any("small pieces" in n for n in dec.prepared.notes)


@pytest.mark.parametrize("count, within", [("knee", 0.99), ("support", 0.94)])
def test_stiffness_moves_the_cut_to_the_softened_band(count, within):
    # a straight tube without necks: no joint of its own. The merge keeps the over-segmentation's
    # boundary nearest the band, which Sec. 6.2 placed among 14 parts, not 2: a little off it
    # (with 70 modes 0.947 at one band, 1.0 with 100: docs/DESIGN.md, "70 modes")
    p, f, _ = capsule_chain(2, bend=0.0, neck=1.0)
    plain = decompose(Shape(p, f), n_parts=2, count=count)
    without = []
    for x0 in (0.45, 1.5):
        band = np.abs(p[:, 0] - x0) < 0.05
        s = np.where(band, 0.05, 1.0)
        away = np.abs(p[:, 0] - x0) > 0.1
        side = (p[:, 0] < x0).astype(int)
        soft = decompose(Shape(p, f), n_parts=2, stiffness=s, count=count)
        assert agreement(soft.labels[away], side[away]) >= within
        without.append(agreement(plain.labels[away], side[away]))
    assert min(without) < 0.9  # one tube cut cannot lie at both places: the test can fail without stiffness
    with pytest.raises(InputError, match="one value per input vertex"):
        decompose(Shape(p, f), stiffness=np.ones(3))
    with pytest.raises(InputError, match="positive"):
        decompose(Shape(p, f), stiffness=-np.ones(len(p)))


def test_hierarchy_returns_a_consistent_tree():
    shape, _ = chain(3)
    dec = decompose(shape, n_parts=2, n_modes=40, hierarchy=True)
    tree = dec.hierarchy
    assert tree and {n["depth"] for n in tree} >= {0}
    leaves = [n for n in tree if n["part"] >= 0]
    assert {n["part"] for n in leaves} == set(range(dec.n_parts))  # merged leaves share a part
    assert sum(n["size"] for n in leaves) == len(dec.prepared.points)
    ids = {n["id"] for n in tree}
    assert all(n["parent"] is None or n["parent"] in ids for n in tree)
    assert "hierarchy" in dec.timings


def test_the_automatic_count_keeps_the_medoid_of_its_starts():
    """Each over-segmentation of OVERSEGMENTS is merged; the result is one of them, whole:
    its start is the clustering shown, its merges the hierarchy. A start K given above them is
    merged the same way from K, K + 2 and K + 4."""
    shape, _ = chain(3)
    auto = decompose(shape, n_modes=30, rigging=False)
    assert auto.clustering.n_parts in OVERSEGMENTS
    assert int(auto.clustering.labels.max()) + 1 == auto.clustering.n_parts
    assert len(auto.clustering.seeds) == auto.clustering.n_parts
    assert np.all(auto.clustering.labels[auto.clustering.seeds] == np.arange(auto.clustering.n_parts))
    assert sum(1 for node in auto.hierarchy if node["part"] >= 0) == auto.n_parts
    given = decompose(shape, n_modes=30, rigging=False, initial_parts=20)
    assert given.clustering.n_parts in (20, 22, 24) and given.error_curve["counts"][-1] == 24


def test_a_start_below_the_over_segmentation_is_split_before_the_merge():
    """`initial_parts` under OVERSEGMENTS: its parts are split with their own fields (Sec. 6.3) up to
    the over-segmentations the merge needs, so 2 parts to start from end as the default does (the
    merge used to start from the 2 and keep them)."""
    p, f, lab = capsule_chain(4)
    auto = decompose(Shape(p, f), rigging=False)
    few = decompose(Shape(p, f), initial_parts=2, rigging=False)
    assert auto.n_parts == few.n_parts == 4
    assert rand_distance(few.labels, auto.labels) <= 0.05
    assert few.clustering.n_parts in OVERSEGMENTS and few.error_curve["counts"][-1] == 2


def test_initial_parts_needs_the_hierarchy():
    shape, _ = chain(3)
    with pytest.raises(InputError, match="initial_parts"):
        decompose(shape, initial_parts=3, hierarchy=False)
    with pytest.raises(InputError, match="initial_parts"):
        decompose(shape, initial_parts=0)


# the factorization decompose picks here: the solids below split or not by backend and BLAS thread count
BACKEND = available_backends()[0]
DEGENERATE = ("the over-segmentation follows the basis the eigensolver picks in degenerate eigenspaces, and the "
              "last merges' P lie near 0.5, so the count flips with the backend and the BLAS threads (not strict: "
              "either outcome is seen); a known defect of count='support', see docs/DESIGN.md")


@pytest.mark.xfail(strict=False, reason="SuperLU, one BLAS thread: 3 parts at scale 1000 (caps apart), 1 at "
                   "scale 1; CHOLMOD, two threads: 1 part; " + DEGENERATE)
def test_a_round_capsule_is_one_part_at_any_scale_and_orientation():
    """Its modes pair up in degenerate eigenspaces whose basis the eigensolver picks
    arbitrarily; the result must not depend on it (it gave 3 parts at scale 1 and 1
    part at 1000 or turned, before the weights were taken per eigenspace)."""
    p, f, _ = capsule_chain(1, bend=0.0)
    for q in (p, p * 1000.0, rigid_motion(p)):
        assert decompose(Shape(q, f), rigging=False).n_parts == 1


def _dense(mesh, n=3000):
    while len(mesh.vertices) < n:
        mesh = mesh.subdivide()
    return np.asarray(mesh.vertices, np.float64), np.asarray(mesh.faces)


@pytest.mark.parametrize("name", [
    "sphere", "torus",
    pytest.param("cube", marks=pytest.mark.xfail(strict=False, reason=(
        "CHOLMOD: 3 parts at one scale; SuperLU: 5 turned, face-centre patches cut along the faint concave ripple "
        "the crease normals' smoothing leaves beside the edges (docs/EXPERIMENTS.md, 'A turned cube'); "
        + DEGENERATE))),
    pytest.param("cylinder", marks=pytest.mark.xfail(BACKEND == "cholmod", strict=False, reason=(
        "with CHOLMOD the cylinder gave 2 parts at one of the scales or orientations; " + DEGENERATE)))])
def test_a_rigid_solid_is_one_part_at_any_scale_and_orientation(name):
    """No articulation, no parts: the 14 parts of the over-segmentation all merge. A
    cube's convex edges were its cheapest cuts (3-5 parts), a cylinder's rims split
    its caps off, and a sphere's degenerate modes gave 1 or 3 parts by scale."""
    import trimesh

    mesh = {"sphere": lambda: trimesh.creation.icosphere(subdivisions=4),
            "cube": trimesh.creation.box,
            "torus": lambda: trimesh.creation.torus(1.0, 0.35, major_sections=64, minor_sections=32),
            "cylinder": lambda: trimesh.creation.cylinder(radius=0.5, height=1.0, sections=48)}[name]()
    p, f = _dense(mesh)  # 6-10k vertices, analysed at full resolution (the next test: subsampled)
    for q in (p, p * 1000.0, rigid_motion(p)):
        assert decompose(Shape(q, f), rigging=False, max_points=len(p)).n_parts == 1


def test_a_subsampled_rigid_solid_is_one_part():
    """A subsampled cube's smoothed normals ripple into faint creases: from 14 parts the merge
    left 5 before the slivers along them went (``merge_slivers``); from 16 it still leaves 3,
    and the medoid of the three starts is the 1 part of the others."""
    import trimesh

    p, f = _dense(trimesh.creation.box())
    assert decompose(Shape(p, f), rigging=False, max_points=5000).n_parts == 1


def test_stray_points_of_a_cloud_leave_its_parts_alone():
    """A scan's outliers, far from every other point: each would be tied to its 4 nearest
    points across the gap (a capsule with 20 of them got a second part); they take the
    part of their nearest point instead."""
    p, lab = limb_star(4)
    clean = decompose(Shape(p), creases=False, rigging=False)
    far = np.random.default_rng(1).normal(0.0, 20.0, (20, 3))
    dirty = decompose(Shape(np.vstack([p, far])), creases=False, rigging=False)
    assert any("stray" in note for note in dirty.prepared.notes)
    assert dirty.n_parts == clean.n_parts
    assert agreement(dirty.labels[: len(p)], clean.labels) >= 0.99
    from scipy.spatial import cKDTree

    _, nearest = cKDTree(p).query(far)  # each stray point takes its nearest point's part
    np.testing.assert_array_equal(dirty.labels[len(p):], dirty.labels[nearest])


def test_a_line_scan_gets_the_parts_of_its_shape():
    """A bent tube scanned as rings 10 times farther apart than the points along each: 27 parts, a ring
    each, before the scan was thinned along its lines; its two segments now."""
    p, _, truth = capsule_chain(2, per_length=8, n_around=160, joint_width=0.2, neck=0.5, bend=50)
    r = decompose(Shape(p), creases=False, rigging=False)
    assert any("line scan" in note for note in r.prepared.notes)
    assert r.n_parts == 2 and agreement(r.labels, truth) >= 0.95


def test_a_mirror_image_and_a_mirror_symmetric_shape():
    """The mirror image gets the same parts, and a shape that is its own mirror image
    gets parts that map onto each other under the mirror."""
    from scipy.spatial import cKDTree

    from modalparts.evaluation.metrics import rand_distance

    # bent in its plane z = 0, its own mirror image through that plane; not round (a straight chain's
    # double eigenvalues make its over-segmentation follow an arbitrary basis: 0.021 for the mirror image)
    p, f, _ = capsule_chain(3)
    dec = decompose(Shape(p, f), rigging=False)
    assert dec.n_parts == 3
    mirrored = p * [1.0, 1.0, -1.0]
    gap, image = cKDTree(p).query(mirrored)
    assert gap.max() < 1e-9  # the chain is its own mirror image: the test can fail
    assert rand_distance(dec.labels, dec.labels[image]) <= 0.02
    flipped = decompose(Shape(p * [-1.0, 1.0, 1.0], f[:, ::-1]), rigging=False)
    assert rand_distance(flipped.labels, dec.labels) <= 0.02


def test_points_left_without_a_part_take_their_nearest_points():
    from modalparts.pipeline import _labelled

    points = np.array([[0.0, 0, 0], [1, 0, 0], [0.1, 0, 0], [0.9, 0, 0]])
    assert _labelled(points, np.array([0, 1, -1, -1])).tolist() == [0, 1, 0, 1]
    assert _labelled(points, np.full(4, -1)).tolist() == [0, 0, 0, 0]


def test_faces_that_point_inwards_or_disagree_give_the_parts_of_outward_ones():
    # the thickness and the creases read the surface's sides from the face order: an inverted file
    # (all faces inwards) got 2 parts where the chain has 4, and other rig joints
    p, f, _ = capsule_chain(4)
    out = decompose(Shape(p, f), rng=0)
    for turned in (np.arange(len(f)), np.flatnonzero(np.random.default_rng(0).random(len(f)) < 0.3)):
        g = f.copy()
        g[turned] = g[turned][:, ::-1]  # all faces inwards; 30% of them (4 -> 5 parts before)
        inv = decompose(Shape(p, g), rng=0)
        assert inv.n_parts == out.n_parts == 4
        assert np.array_equal(inv.labels, out.labels)
        np.testing.assert_allclose(inv.skin_weights, out.skin_weights, atol=1e-6)


def test_a_cloud_of_small_blobs_is_over_segmented_one_part_each():
    # each blob alone is too small for an over-segmentation; the count was 14-18 per blob (24 blobs:
    # a sweep to 432 parts, 36 s), now one per blob, and a large piece beside them keeps its own
    rng = np.random.default_rng(2)
    blobs = [rng.normal(size=(60, 3)) * 0.1 + [3.0 * (k % 8), 3.0 * (k // 8), 0.0] for k in range(24)]
    dec = decompose(Shape(np.concatenate(blobs)), rigging=False)
    assert dec.n_parts == 24 and dec.clustering.n_parts == 24
    assert all(len(np.unique(dec.labels[60 * k:60 * (k + 1)])) == 1 for k in range(24))
    p, _, _ = capsule_chain(3)
    dust = np.concatenate(blobs[:3]) + [0.0, 0.0, 10.0]
    dec = decompose(Shape(np.vstack([p, dust])), rigging=False)
    assert dec.clustering.n_parts <= max(OVERSEGMENTS) + 3
    assert all(len(np.unique(dec.labels[len(p) + 60 * k:len(p) + 60 * (k + 1)])) == 1 for k in range(3))


def test_a_vertex_in_no_face_far_away_is_no_scale():
    # an exporter's sentinel at 1e6, or a stray origin beside a model at map coordinates: the tolerances
    # came from the diagonal of every vertex, and "every face has zero area" (exit 2)
    p, f, _ = capsule_chain(3)
    alone = decompose(Shape(p, f), rigging=False)
    for offset, stray in (([0.0, 0.0, 0.0], [1e6, 1e6, 1e6]), ([5e5, 4.2e6, 100.0], [0.0, 0.0, 0.0])):
        dec = decompose(Shape(np.vstack([p + offset, stray]), f), rigging=False)
        assert np.array_equal(dec.labels[:-1], alone.labels)
    # a cloud's outlier at 1e10: every other point merged into one at its scale ("too few distinct points")
    cloud = decompose(Shape(p), rigging=False)
    far = decompose(Shape(np.vstack([p, [1e10, 0.0, 0.0]])), rigging=False)
    assert np.array_equal(far.labels[:-1], cloud.labels)


def test_a_piece_of_fans_beside_a_mesh_is_stitched():
    # the fanned piece is analysed as a cloud (shape._fanned), the other as a mesh: the stitch took
    # every piece's faces
    import trimesh

    fan = trimesh.creation.cylinder(radius=0.3, height=4, sections=300)
    p, f, _ = capsule_chain(2)
    shape = Shape(np.vstack([fan.vertices, p + [3.0, 0.0, 0.0]]), np.vstack([fan.faces, f + len(fan.vertices)]))
    dec = decompose(shape, max_points=1000)
    assert sorted(d.prepared.faces is None for d in dec.pieces) == [False, True]
    assert dec.skin_weights.shape[0] == len(fan.vertices) + len(p)
    assert len(np.unique(dec.labels[:len(fan.vertices)])) == 1
