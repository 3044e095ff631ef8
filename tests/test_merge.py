"""The automatic count by merging (modalparts.segmentation.merge)."""

import numpy as np
import pytest

from modalparts.analysis.energy import arap_hessian, arap_operators
from modalparts.analysis.modes import compute_modes
from modalparts.analysis.neighborhood import neighborhood
from modalparts.segmentation.creases import crease_normals, edge_capacities
from modalparts.segmentation.merge import (
    SUPPORT,
    boundary_measures,
    boundary_probability,
    medoid,
    merge_parts,
    merge_tree,
    opposed_faces,
    union_roundness,
)
from modalparts.segmentation.thickness import local_thickness
from modalparts.shape import mesh_edges

from shapes import capsule_chain


def _measures(p, f):
    e = mesh_edges(f)
    n = crease_normals(p, e, f, None)
    t = local_thickness(p, n, e)
    return boundary_measures(p, e, edge_capacities(p, n, e, thickness=t), t, n)


def _setup(p, f):
    W = neighborhood(p, f)
    ops = arap_operators(p, W)
    U = compute_modes(arap_hessian(p, W, ops=ops), 40, points=p).vectors
    return ops, U, _measures(p, f)


@pytest.fixture(scope="module")
def halved_chain():
    """A 3-segment chain whose segments are each cut in two at their middle (a flat ring):
    6 parts, 3 of whose boundaries are joints."""
    p, f, seg = capsule_chain(3)
    ring = np.arange(len(p)) // 16
    halves = np.zeros(len(p), np.int64)
    for s in range(3):
        inside = seg == s
        mid = np.median(ring[inside])
        halves[inside] = 2 * s + (ring[inside] > mid)
    return p, f, seg, halves, _setup(p, f)


def test_the_probability_falls_with_a_flat_cut_and_an_even_bend():
    # crease 1 (flat), no thickness change, the union bends all along: no boundary
    assert boundary_probability(np.array([[1.0, 0.0, 0.9, 0.0, 0.3]]))[0] < 0.2
    # a concave crease and a bend gathered at it: a boundary
    assert boundary_probability(np.array([[0.3, 0.3, 0.3, 0.0, 0.3]]))[0] > 0.8
    x = np.array([[0.5, 0.1, 0.5, 0.0, 0.3]])
    # flatter cut: less likely; thicker change: more; a more even bend: less; faces more opposed: less;
    # a rounder union: less
    for k, expected in ((0, -1.0), (1, 1.0), (2, -1.0), (3, -1.0), (4, -1.0)):
        y = x.copy()
        y[0, k] += 0.1
        assert np.sign(boundary_probability(y) - boundary_probability(x))[0] == expected == np.sign(SUPPORT[k])


def test_the_measures_are_free_of_scale():
    p, f, _ = capsule_chain(2)
    e = mesh_edges(f)
    out = []
    for s in (1.0, 1000.0):
        q = p * s
        n = crease_normals(q, e, f, None)
        t = local_thickness(q, n, e)
        bm = boundary_measures(q, e, edge_capacities(q, n, e, thickness=t), t)
        out.append((bm.cost, bm.length, bm.log_thickness - np.log(s)))
    for a, b in zip(*out, strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-6, atol=1e-9)


def test_flat_cuts_merge_and_joints_stay(halved_chain):
    p, f, seg, halves, (ops, U, bm) = halved_chain
    labels, merges = merge_parts(ops, p, U, halves, bm)
    assert labels.max() + 1 == 3 and len(merges) == 3
    table = np.zeros((3, 3))
    np.add.at(table, (seg, labels), 1)
    assert (table.max(axis=1) == table.sum(axis=1)).all()  # each segment whole in one part
    assert all(p_ < 0.5 for *_, p_ in merges)


def test_a_given_count_merges_past_the_joints(halved_chain):
    p, f, seg, halves, (ops, U, bm) = halved_chain
    labels, merges = merge_parts(ops, p, U, halves, bm, n_parts=2)
    assert labels.max() + 1 == 2 and len(merges) == 4
    assert merges[-1][2] > 0.5  # the last merge crossed a joint: the model says so
    np.testing.assert_array_equal(merge_parts(ops, p, U, halves, bm, n_parts=2)[0], labels)  # deterministic


def test_the_tree_holds_every_merge(halved_chain):
    p, f, seg, halves, (ops, U, bm) = halved_chain
    labels, merges = merge_parts(ops, p, U, halves, bm)
    nodes = merge_tree(6, merges, np.bincount(halves), labels)
    assert len(nodes) == 6 + len(merges)
    ids = {n["id"] for n in nodes}
    assert all(n["parent"] is None or n["parent"] in ids for n in nodes)
    roots = [n for n in nodes if n["parent"] is None]
    assert sorted(n["part"] for n in roots) == [0, 1, 2]  # the final parts are the roots
    assert sum(n["size"] for n in roots) == len(p)
    assert all(n["part"] == -1 for n in nodes if n["parent"] is not None)
    for n in nodes:
        if n["children"]:
            assert n["size"] == sum(nodes[c]["size"] for c in n["children"]) or n["parent"] is None


def test_opposed_faces_tell_a_plate_s_two_sides_from_a_limb():
    import trimesh

    sphere = trimesh.creation.icosphere(subdivisions=4)
    p, f = sphere.vertices * [1.0, 0.7, 0.12], sphere.faces  # a flat plate
    bm = _measures(p, f)
    sides = (p[:, 2] > 0).astype(np.int64)  # its front and its back
    assert opposed_faces(bm, sides, np.array([[0, 1]]))[0] > 0.6
    patches = np.where(p[:, 2] > 0, (p[:, 0] > 0).astype(np.int64), 2)  # two patches of its front
    assert opposed_faces(bm, patches, np.array([[0, 1]]))[0] < -0.3
    p, f, seg = capsule_chain(2)  # two segments of a tube, cut at their joint
    assert abs(opposed_faces(_measures(p, f), seg, np.array([[0, 1]]))[0]) < 0.2


def test_union_roundness_tells_a_ball_s_halves_from_a_limb_s_segments():
    """A ball cut into halves reads 1 at any scale and orientation; two segments of a tube
    and the two faces of a plate read low."""
    import trimesh

    from shapes import rigid_motion

    sphere = trimesh.creation.icosphere(subdivisions=4)
    p, f = sphere.vertices, sphere.faces
    halves = (p[:, 0] > 0.3).astype(np.int64)  # not equal halves: the union is the ball all the same
    for q in (p, rigid_motion(p, scale=1000.0), p + 1e9):  # far from the origin too
        assert union_roundness(_measures(q, f), q, halves, np.array([[0, 1]]))[0] > 0.95
    p, f, seg = capsule_chain(2)
    assert union_roundness(_measures(p, f), p, seg, np.array([[0, 1]]))[0] < 0.4
    plate = sphere.vertices * [1.0, 0.7, 0.12]
    sides = (plate[:, 2] > 0).astype(np.int64)
    assert union_roundness(_measures(plate, f), plate, sides, np.array([[0, 1]]))[0] < 0.2


def test_the_medoid_is_the_labeling_the_others_agree_with():
    """Of three merges, two that agree outvote one that cut elsewhere, whatever the ids and
    the order; of two, the first is kept."""
    base = np.repeat([0, 1, 2], 10)
    shifted = base.copy()
    shifted[8:10] = 1  # a boundary two points off
    elsewhere = np.repeat([0, 1], 15)  # one boundary fewer, the other one moved
    assert medoid([elsewhere, base, shifted]) in (1, 2)
    assert medoid([elsewhere, 5 - base, shifted]) in (1, 2)  # ids do not matter
    assert medoid([base, shifted, elsewhere]) == medoid([base, 7 + shifted, elsewhere])
    assert medoid([shifted, base]) == 0 and medoid([base]) == 0
