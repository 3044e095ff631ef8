"""Hierarchical refinement (Sec. 6.3) and the merge of needless splits."""

import numpy as np
import pytest

from modalparts import Shape, decompose
from modalparts.analysis.energy import arap_hessian, arap_operators
from modalparts.analysis.modes import compute_modes
from modalparts.analysis.neighborhood import neighborhood
from modalparts.evaluation.metrics import rand_distance
from modalparts.pipeline import _lengths
from modalparts.segmentation.hierarchy import Node, merge_rigid_neighbours, settle_count, smallest_kappa
from modalparts.segmentation.local_modes import part_forms

from shapes import agreement, capsule_chain


def test_merge_rejoins_a_split_segment_and_keeps_the_joints():
    p, f, lab = capsule_chain(3, n_around=12, per_length=16)
    W = neighborhood(p, f)
    ops = arap_operators(p, W)
    U = compute_modes(arap_hessian(p, W, ops=ops), 60, points=p).vectors
    # the middle segment cut in two across its axis: 4 parts, one split needless
    split = lab.copy()
    mid = np.flatnonzero(lab == 1)
    q = p[mid] - p[mid].mean(axis=0)
    t = q @ np.linalg.svd(q, full_matrices=False)[2][0]
    split[mid[t > np.median(t)]] = 3
    A, S = part_forms(ops, U, split, 4)
    whole = smallest_kappa(A[1] + A[3], S[1] + S[3])  # the segment
    across = smallest_kappa(A[0] + A[1], S[0] + S[1])  # a segment and a half across a joint
    assert whole > across
    out, A2, S2 = merge_rigid_neighbours(ops, U, split, W, np.sqrt(whole * across))
    assert out.max() == 2 and agreement(out, lab) == 1.0
    # the merged part's forms are the sums of its parts'
    j = out[mid[0]]
    np.testing.assert_allclose(A2[j], A[1] + A[3])
    np.testing.assert_allclose(S2[j], S[1] + S[3])
    # a threshold above every union merges nothing
    same, _, _ = merge_rigid_neighbours(ops, U, split, W, 10 * whole)
    assert agreement(same, split) == 1.0 and same.max() == 3


def test_hierarchy_result_does_not_depend_on_the_initial_count():
    p, f, lab = capsule_chain(4)
    few = decompose(Shape(p, f), initial_parts=2, count="knee", rigging=False)
    many = decompose(Shape(p, f), initial_parts=9, count="knee", rigging=False)
    assert few.n_parts == many.n_parts
    assert rand_distance(few.labels, many.labels) <= 0.05
    # and neither collapsed: every final part lies within one true segment
    for dec in (few, many):
        table = np.zeros((dec.n_parts, lab.max() + 1))
        np.add.at(table, (dec.labels, lab), 1)
        assert (table.max(axis=1) / table.sum(axis=1)).min() >= 0.9


def test_split_gain_is_scale_free_and_infinite_for_rigid_children():
    from modalparts.segmentation.hierarchy import split_gain

    rng = np.random.default_rng(0)
    pts = rng.normal(size=(400, 3))
    region = np.ones(400, bool)
    sub = (pts[:, 0] > 0).astype(np.int64)
    s_all = pts.var(axis=0).sum()
    s_half = [pts[sub == c].var(axis=0).sum() for c in (0, 1)]
    # children whose kappa_1 grows exactly as one over their spread: gain 1
    kids = [s_all / s for s in s_half]
    assert np.isclose(split_gain(pts, region, sub, 1.0, kids), 1.0)
    # the same split of the shape scaled by 10, kappa scaled by 1/100: the same gain
    assert np.isclose(split_gain(10 * pts, region, sub, 0.01, [0.01 * k for k in kids]), 1.0)
    assert split_gain(pts, region, sub, 1.0, [None, kids[1]]) == np.inf


def test_rigid_fields_and_participation_are_measured_on_the_region():
    from modalparts.analysis.articulation import participation
    from modalparts.analysis.rigid_fit import nonrigid_fraction

    rng = np.random.default_rng(1)
    pts = rng.normal(size=(200, 3))
    rigid = (np.array([0.3, -0.1, 0.2]) + np.cross(np.array([0.0, 0.5, 1.0]), pts)).ravel()
    bend = np.zeros((200, 3))
    bend[:, 2] = pts[:, 0] ** 2  # no rigid motion explains it
    nr = nonrigid_fraction(pts, np.stack([rigid, bend.ravel()], axis=1))
    assert nr[0] < 1e-10 and nr[1] > 0.3
    # participation: deformation spread over every point vs carried by 10 of 200
    E = np.zeros((200, 2))
    E[:, 0] = 1.0
    E[:10, 1] = 1.0
    assert np.allclose(participation(E), [1.0, 0.05])


@pytest.mark.parametrize("collinear", [False, True])
def test_nonrigid_fraction_is_the_residual_of_the_rigid_least_squares(collinear):
    """The closed form (translations and rotations about the centroid) against the per-point
    least-squares fit of fit_parts, also for points on a line (a rank-2 inertia tensor)."""
    from modalparts.analysis.rigid_fit import fit_data, fit_parts, nonrigid_fraction

    rng = np.random.default_rng(2)
    pts = rng.normal(size=(50, 3)) * [3.0, 1.0, 0.5] + 10.0
    if collinear:
        pts = np.outer(rng.normal(size=50), [1.0, 2.0, -1.0]) + 10.0
    U = rng.normal(size=(150, 4))
    U[:, 0] = (np.array([1.0, 2.0, 3.0]) + np.cross([0.2, -0.4, 0.1], pts)).ravel()  # rigid
    data = fit_data(pts, U, np.ones(4))
    X = fit_parts(data, np.zeros(50, np.int64), 1)[0]
    fitted = X[:3].T[None] + np.cross(X[3:].T[None], data.P[:, None, :])
    resid = ((data.U - fitted.transpose(0, 2, 1)) ** 2).sum(axis=(0, 1)) / (data.U ** 2).sum(axis=(0, 1))
    got = nonrigid_fraction(pts, U)
    assert got[0] < 1e-12
    np.testing.assert_allclose(got[1:], resid[1:], rtol=1e-6)


def test_hierarchy_keeps_capsules_whole_and_cuts_the_joints():
    # a capsule's softest field bends it all along: no joint, so it is not halved; the
    # paper's stop alone (kappa_1 > lambda_Nt) halves every capsule of this chain
    p, f, lab = capsule_chain(4)
    dec = decompose(Shape(p, f), n_parts=4, count="knee", rigging=False)
    assert dec.n_parts == 4 and agreement(dec.labels, lab) >= 0.95
    tree = dec.hierarchy
    assert all(n["depth"] == 0 for n in tree)  # no part was split


def test_softest_participation_is_that_of_the_first_nonrigid_local_field():
    from modalparts.analysis.articulation import participation
    from modalparts.analysis.energy import arap_operators, local_rigidity
    from modalparts.analysis.neighborhood import neighborhood
    from modalparts.segmentation.hierarchy import nonrigid_fields, softest_participation
    from modalparts.segmentation.local_modes import local_fields, part_forms

    p, f, lab = capsule_chain(3, n_around=10, per_length=12)
    ops = arap_operators(p, neighborhood(p, f))
    region = lab <= 1
    # a field that moves the region rigidly and deforms only the edges leaving it: its energy
    # on the region is tiny, so it is the region's softest field, and it must be skipped
    shift = np.zeros((len(p), 3))
    shift[region, 0] = 1.0
    rng = np.random.default_rng(0)
    U = np.linalg.qr(np.column_stack([shift.ravel(), rng.normal(size=(3 * len(p), 11))]))[0]
    A, S = part_forms(ops, U, lab, 3)
    raw = local_fields(ops, U, region, A[0] + A[1], S[0] + S[1], n_fields=8)
    lf = nonrigid_fields(ops, p, U, region, A[0] + A[1], S[0] + S[1], n_fields=8)
    assert len(lf.kappa) < len(raw.kappa)  # the rigid field was dropped
    share = softest_participation(ops, p, U, region, A[0] + A[1], S[0] + S[1], n_fields=8)
    assert np.isclose(share, participation(lf.rigidity[region, :1])[0], rtol=1e-9)
    first = participation(local_rigidity(ops, raw.fields[:, :1], mask=region)[region])[0]
    assert not np.isclose(share, first)  # not the softest field's, which is rigid on the region
    # every field rigid on the region: nothing to measure
    assert softest_participation(ops, p, U, region, A[0] + A[1], S[0] + S[1], n_fields=8, rigid_share=1.1) is None


def _tree_ok(dec):
    leaves = [n for n in dec.hierarchy if n["part"] >= 0]
    ids = {n["id"] for n in dec.hierarchy}
    return ({n["part"] for n in leaves} == set(range(dec.n_parts))
            and sum(n["size"] for n in leaves) == len(dec.prepared.points)
            and all(n["parent"] is None or n["parent"] in ids for n in dec.hierarchy))


@pytest.mark.parametrize("count", ["support", "knee"])
@pytest.mark.parametrize("segments, asked", [(4, 2), (3, 5)])
def test_a_given_count_is_kept(segments, asked, count):
    p, f, lab = capsule_chain(segments)
    free = decompose(Shape(p, f), initial_parts=asked if count == "knee" else None, count=count, rigging=False)
    assert free.n_parts == segments  # the hierarchy alone leaves the count: the test can fail
    dec = decompose(Shape(p, f), n_parts=asked, count=count, rigging=False)
    assert dec.n_parts == asked and _tree_ok(dec)
    table = np.zeros((segments, asked))  # segments x parts
    np.add.at(table, (lab, dec.labels), 1)
    if asked < segments:  # the merges join whole segments: each segment lies in one part
        assert (table.max(axis=1) / table.sum(axis=1)).min() >= 0.95
    else:  # the splits cut inside segments: each part lies in one segment, and every segment keeps a part
        # 0.950 measured with count="support" (its extra cuts are the over-segmentation's, placed among 14)
        assert (table.max(axis=0) / table.sum(axis=0)).min() >= 0.93
        assert len({int(x) for x in table.argmax(axis=0)}) == segments


def test_settle_count_keeps_forms_labels_and_tree_consistent():
    p, f, lab = capsule_chain(4)
    W = neighborhood(p, f)
    ops = arap_operators(p, W)
    U = compute_modes(arap_hessian(p, W, ops=ops), 40, points=p).vectors
    lengths = _lengths(p, W)
    merged = np.minimum(lab, 2)  # segments 2 and 3 merged: two leaves share part 2
    for target in (2, 4):
        nodes = [Node(i, None, 0, None, int((lab == i).sum()), part=min(i, 2)) for i in range(4)]
        out, A, S = settle_count(ops, p, U, merged, W, lengths, target, forms=part_forms(ops, U, merged, 3),
                                 nodes=nodes, min_points=30)
        assert out.min() == 0 and out.max() == target - 1
        A2, S2 = part_forms(ops, U, out, target)  # the reduced matrices follow the labels
        np.testing.assert_allclose(A, A2, atol=1e-12 * np.abs(A2).max())
        np.testing.assert_allclose(S, S2, atol=1e-12 * np.abs(S2).max())
        leaves = [n for n in nodes if n.part >= 0]
        assert {n.part for n in leaves} == set(range(target))
        assert all(n.parent is None or n.parent < len(nodes) for n in nodes)
    # the split of the shared part found the joint between its segments, and its
    # halves hang under a new node of the union's size; the merged leaves are spent
    table = np.zeros((4, 4))
    np.add.at(table, (out, lab), 1)
    assert (table.max(axis=1) / table.sum(axis=1)).min() >= 0.9 and len(set(table.argmax(axis=1))) == 4
    top = nodes[4]
    assert top.part == -1 and top.size == int((merged == 2).sum())
    assert [n.parent for n in nodes[5:]] == [4, 4] and sum(n.size for n in nodes[5:]) == top.size
    assert nodes[2].part == nodes[3].part == -1
    assert sum(n.size for n in nodes if n.part >= 0) == len(p)
