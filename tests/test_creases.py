"""Boundaries moved onto concave creases (modalparts.segmentation.creases)."""

import numpy as np
import pytest
import scipy.sparse as sp
import trimesh
from scipy.spatial import cKDTree

from modalparts import Shape, decompose
from modalparts.evaluation.metrics import rand_distance
from modalparts.segmentation.creases import (
    cloud_normals,
    crease_normals,
    dense_normals,
    edge_capacities,
    snap_to_creases,
    taubin_smooth,
)
from modalparts.segmentation.thickness import local_thickness
from modalparts.shape import mesh_edges, spread_sample, vertex_normals

from shapes import capsule_chain, lollipop


def _boundary_x(points, faces, labels):
    e = mesh_edges(faces)
    cut = e[labels[e[:, 0]] != labels[e[:, 1]]]
    return points[cut.ravel(), 0]


def _tube(neck):
    p, f, _ = capsule_chain(2, bend=0.0, neck=neck)
    return p, f


def test_a_concave_edge_costs_less_than_a_convex_or_flat_one():
    # three edges of length 1: flat, convex (normals spread apart), concave (normals meet)
    points = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0], [0, 2, 0], [1, 2, 0]], float)
    t = np.deg2rad(30)
    normals = np.array([[0, 0, 1], [0, 0, 1],
                        [-np.sin(t), 0, np.cos(t)], [np.sin(t), 0, np.cos(t)],
                        [np.sin(t), 0, np.cos(t)], [-np.sin(t), 0, np.cos(t)]])
    edges = np.array([[0, 1], [2, 3], [4, 5]])
    flat, convex, concave = edge_capacities(points, normals, edges)
    assert concave < 0.6 * flat
    assert convex == pytest.approx(flat)  # convex edges cost what flat ones do (a cube is no set of creases)
    _, convex, concave = edge_capacities(points, normals, edges, convex=0.1)  # Katz and Tal's
    assert concave < convex < flat


def test_a_boundary_moves_onto_the_neck_of_a_tube():
    p, f = _tube(neck=0.5)  # the joint (the narrowest ring) at x = 1
    labels = (p[:, 0] > 1.2).astype(np.int64)  # cut 0.2 beyond it
    snapped = snap_to_creases(p, labels, mesh_edges(f), vertex_normals(p, f))
    before, after = _boundary_x(p, f, labels), _boundary_x(p, f, snapped)
    assert abs(before.mean() - 1.2) < 0.05
    assert abs(after.mean() - 1.0) < 0.05
    # the points far from the boundary keep their parts
    far = np.abs(p[:, 0] - 1.1) > 0.45
    assert np.array_equal(snapped[far], labels[far])


def test_without_a_crease_the_cut_stays_short_and_in_place():
    p, f = _tube(neck=1.0)  # a straight tube of constant radius
    labels = (p[:, 0] > 1.0).astype(np.int64)
    snapped = snap_to_creases(p, labels, mesh_edges(f), vertex_normals(p, f))
    x = _boundary_x(p, f, snapped)
    assert x.std() < 0.03  # a ring around the tube, not a slanted or wandering cut
    assert abs(x.mean() - 1.0) < 0.3


def test_only_restricts_the_pairs_that_move():
    p, f = _tube(neck=0.5)
    labels = (p[:, 0] > 1.2).astype(np.int64)
    kept = snap_to_creases(p, labels, mesh_edges(f), vertex_normals(p, f), only=[5])
    assert np.array_equal(kept, labels)


def test_taubin_smoothing_removes_noise_and_keeps_the_size():
    m = trimesh.creation.icosphere(subdivisions=4)
    p, f = np.asarray(m.vertices), np.asarray(m.faces)
    noisy = p * (1.0 + np.random.default_rng(0).normal(0.0, 0.03, (len(p), 1)))
    r = np.linalg.norm(taubin_smooth(noisy, mesh_edges(f), 150), axis=1)
    assert np.linalg.norm(noisy, axis=1).std() > 0.025 and r.std() < 0.009  # measured 0.0073
    assert abs(r.mean() - 1.0) < 0.02  # measured 1.011; without the mu steps (Laplacian smoothing) 0.81
    lap = np.linalg.norm(taubin_smooth(noisy, mesh_edges(f), 150, mu=0.0), axis=1)
    assert lap.mean() < 0.9
    assert np.array_equal(taubin_smooth(noisy, mesh_edges(f), 0), noisy)


def test_smoothed_normals_find_a_neck_under_noise():
    p, f = _tube(neck=0.6)  # the neck at x = 1
    e = mesh_edges(f)
    labels = (p[:, 0] > 1.2).astype(np.int64)
    d = np.linalg.norm(np.ptp(p, axis=0))

    def miss(lab):  # how far the cut lies from the neck, and how ragged it is
        x = _boundary_x(p, f, lab)
        return abs(x.mean() - 1.0) + x.std()

    raw, smooth = [], []
    for seed in range(4):  # noise along the normals, 2% of the diagonal
        q = p + vertex_normals(p, f) * np.random.default_rng(seed).normal(0.0, 0.02 * d, (len(p), 1))
        raw.append(miss(snap_to_creases(q, labels, e, vertex_normals(q, f))))
        smooth.append(miss(snap_to_creases(q, labels, e, crease_normals(q, e, f))))
    # measured: raw 0.02-0.06, smoothed 0.03 (with a band of 0.25, raw 0.03-0.29)
    assert max(smooth) < 0.05 and max(smooth) <= max(raw)


def _knn_edges(points, k=8):
    _, nb = cKDTree(points).query(points, k + 1)
    e = np.sort(np.column_stack([np.repeat(np.arange(len(points)), k), nb[:, 1:].ravel()]), axis=1)
    return np.unique(e, axis=0)


def test_cloud_normals_point_outwards():
    sphere = trimesh.creation.icosphere(subdivisions=3)
    rng = np.random.default_rng(0)
    pts = np.asarray(sphere.vertices) * (1 + 0.002 * rng.standard_normal((len(sphere.vertices), 1)))
    n = cloud_normals(pts, _knn_edges(pts))
    assert (np.einsum("ij,ij->i", n, pts / np.linalg.norm(pts, axis=1, keepdims=True)) > 0.9).all()


def _fold(spacing, rng):
    """Samples of a concave fold: the floor z = 0 (x > 0) and the wall x = 0 (z > 0), 2 x 2 each,
    jittered; with the true normals (+z on the floor, +x on the wall)."""
    g = np.arange(spacing / 2, 2.0, spacing)
    u, v = (a.ravel() for a in np.meshgrid(g, np.arange(-1.0, 1.0, spacing)))
    floor = np.column_stack([u, v, np.zeros_like(u)])
    wall = np.column_stack([np.zeros_like(u), v, u])
    p = np.concatenate([floor, wall]) + rng.normal(0.0, 0.05 * spacing, (2 * len(u), 3))
    truth = np.repeat([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0]], len(u), axis=0)
    return p, truth


def test_dense_normals_keep_a_crease_sharp():
    rng = np.random.default_rng(0)
    coarse_p, truth = _fold(0.1, rng)
    dense_p, _ = _fold(0.05, rng)  # four samples per analysis point
    e = _knn_edges(coarse_p, k=6)  # about a mesh's 1-ring, as the pipeline's cut graph of a cloud
    coarse = cloud_normals(coarse_p, e)
    coarse *= np.sign(np.einsum("ij,ij->i", coarse, truth))[:, None]  # the fold is open: orient by the truth
    cell = cKDTree(coarse_p).query(dense_p)[1]
    dense = dense_normals(dense_p, cell, coarse)
    err = lambda n: np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", n, truth), -1, 1)))  # noqa: E731
    near = np.maximum(coarse_p[:, 0], coarse_p[:, 2]) < 0.2  # within two spacings of the crease
    # measured: within two spacings of the crease 12.5 degrees off (coarse) against 9.8 (dense), on
    # the flat 2.1 against 0.9 (the jitter, which a shape's mean bend then holds less of)
    assert err(dense)[near].mean() < 0.85 * err(coarse)[near].mean()
    assert err(dense)[~near].mean() < 0.6 * err(coarse)[~near].mean()
    assert np.array_equal(dense_normals(coarse_p[:5], np.arange(5), coarse[:5]), coarse[:5])  # too few samples


def test_a_cloud_boundary_moves_onto_the_neck_too():
    p, _ = _tube(neck=0.5)
    e = _knn_edges(p)
    labels = (p[:, 0] > 1.2).astype(np.int64)
    snapped = snap_to_creases(p, labels, e, cloud_normals(p, e))
    cut = e[snapped[e[:, 0]] != snapped[e[:, 1]]]
    assert abs(p[cut.ravel(), 0].mean() - 1.0) < 0.07


def test_decompose_snaps_by_default():
    p, f, truth = capsule_chain(3)
    on = decompose(Shape(p, f), n_parts=3, hierarchy=False, rigging=False)
    off = decompose(Shape(p, f), n_parts=3, hierarchy=False, rigging=False, creases=False)
    assert on.parameters["creases"] and not off.parameters["creases"]
    assert "creases" in on.timings and "creases" not in off.timings
    assert rand_distance(on.labels, truth) <= rand_distance(off.labels, truth) + 0.005
    assert rand_distance(on.labels, truth) < 0.03
    # a point cloud takes the same path through estimated normals: an even sample of the surface (the
    # chain's own vertices are rings, a line scan that is thinned; 0.186 at 3 parts)
    dense = trimesh.sample.sample_surface(trimesh.Trimesh(p, f, process=False), 20000, seed=0)[0]
    q = np.asarray(dense)[spread_sample(dense, len(p))]
    cloud = decompose(Shape(q), n_parts=3, hierarchy=False, rigging=False)
    plain = decompose(Shape(q), n_parts=3, hierarchy=False, rigging=False, creases=False)
    near = truth[cKDTree(p).query(q)[1]]
    # 0.014 measured, 0.054 without creases
    assert "creases" in cloud.timings and rand_distance(cloud.labels, near) < 0.03
    assert rand_distance(cloud.labels, near) <= rand_distance(plain.labels, near) + 0.005


def test_creases_keep_every_part_and_are_deterministic():
    p, f, _ = capsule_chain(4, bend=50.0)
    a = decompose(Shape(p, f), n_parts=4, rigging=False, creases=True)
    b = decompose(Shape(p, f), n_parts=4, rigging=False, creases=True)
    assert np.array_equal(a.labels, b.labels)
    assert a.n_parts == 4 and np.bincount(a.labels).min() > 50


def test_a_subsampled_mesh_cuts_on_its_cells_with_the_input_normals():
    p, f, truth = capsule_chain(3)
    dec = decompose(Shape(p, f), n_parts=3, rigging=False, creases=True, max_points=600)
    assert dec.prepared.subsampled and "creases" in dec.timings
    # 0.018 measured; 0.032 without creases, 0.021 with the faces turned inside out (0.047 before the
    # normals were smoothed)
    assert rand_distance(dec.labels, truth) < 0.027


def test_with_the_thickness_a_cut_goes_to_where_a_stick_leaves_the_ball():
    # a stick tapering fivefold away from a ball: its thinnest rings are near the tip,
    # its crease where it leaves the ball (x = 1); the cut starts at x = 1.8
    p, f = lollipop(root=0.4, tip=0.08)
    e, n = mesh_edges(f), vertex_normals(p, f)
    labels = (p[:, 0] > 1.8).astype(np.int64)
    plain = _boundary_x(p, f, snap_to_creases(p, labels, e, n))
    thick = _boundary_x(p, f, snap_to_creases(p, labels, e, n, thickness=local_thickness(p, n, e)))
    assert abs(np.median(thick) - 1.0) < 0.15  # measured 1.09
    assert np.median(plain) > 2.0  # by length alone the cut runs out along the stick, to thinner rings: 2.53


def test_a_subsampled_cloud_takes_its_crease_normals_from_its_samples():
    import modalparts.pipeline as pl
    from modalparts.analysis.neighborhood import neighborhood
    from modalparts.shape import prepare

    samples, _ = trimesh.sample.sample_surface_even(trimesh.creation.box(), 12000, seed=0)  # a unit cube, scanned
    samples = samples + 0.002 * np.random.default_rng(0).standard_normal(samples.shape)
    shape = Shape(np.asarray(samples, np.float64))
    prep = prepare(shape, max_points=1500)
    assert prep.subsampled
    P, W = prep.points, neighborhood(prep.points, None)
    side = np.argmax(np.abs(P), axis=1)
    truth = np.zeros_like(P)
    truth[np.arange(len(P)), side] = np.sign(P[np.arange(len(P)), side])  # the normal of the nearest face
    g = sp.triu(sp.coo_matrix(W), k=1).tocoo()
    own = crease_normals(P, np.column_stack([g.row, g.col]), iterations=0)
    dense = pl._stage_cut(shape, prep, W)["normals"]
    err = lambda n: np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", n, truth), -1, 1)))  # noqa: E731
    near = 0.5 - np.sort(np.abs(P), axis=1)[:, 1] < 0.06  # within about a spacing of an edge
    # measured: near the edges 36 degrees off on average from the analysis points alone, 26 from the
    # samples (a point on an edge has no one true normal); on the faces 3.4 and 1.5
    assert err(dense)[near].mean() < 0.8 * err(own)[near].mean()
    assert err(dense)[~near].mean() < 0.6 * err(own)[~near].mean()
