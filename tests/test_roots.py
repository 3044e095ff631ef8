"""Joints at limb roots (issue 20, item 2): a part that keeps the upper stretch of a thinner limb gets a bone
there, so that the limb swings from the body and not only from its cut."""

import numpy as np
import scipy.sparse as sp
from scipy.spatial import cKDTree

from modalparts.pipeline import rig
from modalparts.rigging.roots import limb_roots


def _body_and_limb(limb_radius=0.1, cut=1.6, n_tube=2500):
    """Points of a ball of radius 0.5 and a tube along +x from it to x = 2; the body's part holds the
    tube up to x = `cut`. Returns points, their kNN graph, a thickness (the ball's radius on the ball,
    the tube's on the tube) and the labels."""
    rng = np.random.default_rng(0)
    v = rng.standard_normal((3000, 3))
    ball = 0.5 * v / np.linalg.norm(v, axis=1, keepdims=True)
    ball = ball[ball[:, 0] < 0.5 * np.cos(np.arcsin(min(limb_radius / 0.5, 1.0)))]
    x = rng.uniform(0.45, 2.0, n_tube)
    a = rng.uniform(0, 2 * np.pi, n_tube)
    tube = np.c_[x, limb_radius * np.cos(a), limb_radius * np.sin(a)]
    points = np.vstack([ball, tube])
    t = np.r_[np.full(len(ball), 0.5), np.full(len(tube), limb_radius)]
    _, nn = cKDTree(points).query(points, 9)
    rows = np.repeat(np.arange(len(points)), 8)
    W = sp.csr_matrix((np.ones(len(rows)), (rows, nn[:, 1:].ravel())), shape=(len(points),) * 2)
    W = ((W + W.T) > 0).astype(float)
    labels = np.r_[np.zeros(len(ball), np.int64), np.where(x < cut, 0, 1)]
    return points, W, t, labels


def test_the_stretch_of_a_thin_limb_in_the_body_gets_a_bone_of_its_own():
    points, W, t, labels = _body_and_limb()
    regions, part_of, limb_of = limb_roots(labels, W, t, min_size=10)
    assert part_of.tolist() == [0, 1, 0] and limb_of.tolist() == [-1, -1, 1]  # one root, in the body, to the limb
    root = regions == 2
    assert (labels[root] == 0).all() and (regions[labels == 1] == 1).all()  # the limb's part is untouched
    # the root is the limb's stretch inside the body's part, from where it leaves the ball to the cut
    assert np.all(points[root, 0] > 0.4)
    in_body = (labels == 0) & (points[:, 0] > 0.55)
    assert root[in_body].mean() > 0.95


def test_a_tapering_thigh_is_all_root_up_to_the_body():
    """A thigh that thickens towards the body (a cow's haunch): the root runs up to where the shape is
    as thick as the body's part, so that the leg swings from the hip and not from half-way up the thigh
    (the root stopped at the geometric mean of the body's and the neck's thickness: cow-7 erred 3.4%)."""
    points, W, t, labels = _body_and_limb()
    x = points[:, 0]
    thigh = (t < 0.5) & (x < 1.6)
    t = t.copy()
    t[thigh] = 0.1 + 0.35 * (1.6 - x[thigh]) / 1.15  # 0.45 where it leaves the ball, 0.1 at the cut
    regions, part_of, limb_of = limb_roots(labels, W, t, min_size=10)
    assert part_of.tolist() == [0, 1, 0] and limb_of.tolist() == [-1, -1, 1]
    root = regions == 2
    assert root[thigh & (x > 0.55)].mean() > 0.95
    assert not root[t >= 0.5].any()  # the ball stays the body's


def test_no_root_where_the_limb_is_as_thick_as_the_body():
    points, W, _, labels = _body_and_limb()
    regions, part_of, limb_of = limb_roots(labels, W, np.full(len(points), 0.3), min_size=10)
    assert part_of.tolist() == [0, 1] and np.array_equal(regions, labels)


def test_no_root_that_would_take_most_of_the_part():
    points, W, t, labels = _body_and_limb(cut=1.9, n_tube=6000)  # the body's part is more tube than ball
    regions, part_of, limb_of = limb_roots(labels, W, t, min_size=10)
    assert part_of.tolist() == [0, 1] and np.array_equal(regions, labels)


def test_the_rig_hangs_the_limb_from_its_root_and_the_root_from_the_body():
    points, W, t, labels = _body_and_limb()
    rng = np.random.default_rng(1)
    U = np.linalg.qr(rng.standard_normal((3 * len(points), 8)))[0]  # any fields: only the structure is tested
    weights, skel = rig(points, W, U, np.ones(8), labels, n_fields=8, thickness=t)
    assert weights.shape == (len(points), 3) and np.allclose(weights.sum(axis=1), 1.0)
    assert skel.part_of.tolist() == [0, 1, 0] and skel.names == ["part_0", "part_1", "part_0_1"]
    assert skel.root == 0 and skel.parents.tolist() == [-1, 2, 0]
    assert 0.35 < skel.heads[2, 0] < 0.75  # the hip: where the limb leaves the ball
    assert 1.4 < skel.heads[1, 0] < 1.8  # the knee: the parts' cut
    joints = skel.as_dict()["joints"]
    assert [j["part"] for j in joints] == [0, 1, 0] and joints[2]["name"] == "part_0_1"
    _, plain = rig(points, W, U, np.ones(8), labels, n_fields=8)  # without the thickness: a bone per part
    assert plain.parts is None and plain.parents.tolist() == [-1, 0]


def _thick_root(labels):
    """The thickness of a limb whose stretch inside the body is as thick as the body (a cow's upper
    front leg in its chest): no neck at the cut, so no root grows by thickness."""
    return np.where(labels == 1, 0.1, 0.5)


def test_a_split_of_the_body_gives_the_root_that_thickness_cannot():
    points, W, _, labels = _body_and_limb()
    t = _thick_root(labels)
    stretch = (labels == 0) & (points[:, 0] > 0.45)

    def split(part):
        assert part == 0
        return np.where(labels == 0, stretch.astype(np.int64), -1)

    _, part_of, _ = limb_roots(labels, W, t, min_size=10)
    assert part_of.tolist() == [0, 1]  # no neck: no root grown
    regions, part_of, limb_of = limb_roots(labels, W, t, min_size=10, split=split)
    assert part_of.tolist() == [0, 1, 0] and limb_of.tolist() == [-1, -1, 1]
    assert np.array_equal(regions == 2, stretch)


def test_no_root_from_the_split_piece_that_is_most_of_the_part_or_touches_two_limbs():
    points, W, _, labels = _body_and_limb()
    t = _thick_root(labels)
    stretch = (labels == 0) & (points[:, 0] > 0.45)
    # the piece at the limb is the part's largest (the ball split in two smaller ones): the body, not a root
    pieces = np.where(stretch, 0, np.where(points[:, 0] < 0, 1, 2))
    assert np.argmax(np.bincount(pieces[labels == 0])) == 0 and stretch.sum() < (labels == 0).sum() // 2
    regions, part_of, _ = limb_roots(labels, W, t, min_size=10, split=lambda part: np.where(labels == 0, pieces, -1))
    assert part_of.tolist() == [0, 1]
    # a second limb leaves the ball at -x; one piece holding both limbs' boundaries is neither's root
    two = labels.copy()
    two[(labels == 0) & (points[:, 0] < -0.35)] = 2
    t2 = np.where(two == 2, 0.1, t)
    both = (two == 0) & ((points[:, 0] > 1.0) | (points[:, 0] < -0.3))
    regions, part_of, _ = limb_roots(two, W, t2, min_size=10,
                                     split=lambda part: np.where(two == 0, both.astype(np.int64), -1))
    assert part_of.tolist() == [0, 1, 2]


def test_nothing_hangs_from_a_limb_root_but_its_limb():
    """Three regions around one point: 1 and 2 overlap most, so Eq. 16's tree joins them; with 1 a
    closed limb root (bonded to 0), 2 hangs from 0 instead."""
    from modalparts.rigging.skeleton import skeleton

    rng = np.random.default_rng(0)
    points = np.c_[rng.uniform(-1, 1, (3000, 2)), np.zeros(3000)]
    angle = np.arctan2(points[:, 1], points[:, 0])
    labels = np.digitize(angle, [-np.pi / 3, np.pi / 3]).astype(np.int64)  # three sectors
    _, nn = cKDTree(points).query(points, 9)
    rows = np.repeat(np.arange(len(points)), 8)
    W = sp.csr_matrix((np.ones(len(rows)), (rows, nn[:, 1:].ravel())), shape=(len(points),) * 2)
    W = ((W + W.T) > 0).astype(float)
    weights = np.eye(3)[labels] + 0.01
    weights[:, 1] += 0.5 * (labels == 2)  # 1 and 2 blend most
    weights /= weights.sum(axis=1, keepdims=True)
    free = skeleton(points, labels, weights, labels, W, bonds=np.array([[0, 1]]))
    closed = skeleton(points, labels, weights, labels, W, bonds=np.array([[0, 1]]), closed=np.array([1]))
    tree = {tuple(sorted((j, int(p)))) for j, p in enumerate(free.parents) if p >= 0}
    assert (1, 2) in tree
    tree = {tuple(sorted((j, int(p)))) for j, p in enumerate(closed.parents) if p >= 0}
    assert tree == {(0, 1), (0, 2)}
