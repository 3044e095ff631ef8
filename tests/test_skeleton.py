import numpy as np

from modalparts import decompose
from modalparts.rigging.skinning import joint_tree
from modalparts.shape import Shape

from shapes import capsule_chain, limb_star


def _true_joints(points, faces, lab):
    """Mean of the edge midpoints between consecutive true segments."""
    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    out = {}
    for a, b in e:
        if lab[a] != lab[b]:
            key = tuple(sorted((lab[a], lab[b])))
            out.setdefault(key, []).append(0.5 * (points[a] + points[b]))
    return {k: np.mean(v, axis=0) for k, v in out.items()}


def test_chain_skeleton_is_the_chain(chain4):
    p, f, lab, dec = chain4
    sk = dec.skeleton
    truth = np.array([np.bincount(lab[dec.labels == j]).argmax() for j in range(4)])
    # the MST links consecutive segments only
    pairs = {tuple(sorted((truth[a], truth[b]))) for a, b in sk.edges}
    assert pairs == {(0, 1), (1, 2), (2, 3)}
    assert truth[sk.root] in (1, 2)  # the mass centroid of a chain: a middle segment
    # joints sit at the true joints (within 10% of a segment length; boundaries are ~98% right)
    tj = _true_joints(p, f, lab)
    for j in range(4):
        if sk.parents[j] < 0:
            continue
        key = tuple(sorted((truth[j], truth[sk.parents[j]])))
        assert np.linalg.norm(sk.heads[j] - tj[key]) < 0.1
    # the two end segments' bones end at the centre of their caps: on the axis, inside the
    # surface (the farthest point, the pole, lies on it), at the far end
    rings = p[:-2].reshape(-1, 16, 3).mean(axis=1)  # the tube's centreline (16 points a ring)
    leaves = [j for j in range(4) if not (sk.parents == j).any()]
    assert len(leaves) == 2
    for j in leaves:
        t = sk.tails[j]
        assert np.linalg.norm(p[-2:] - t, axis=1).min() > 0.03
        assert np.linalg.norm(rings - t, axis=1).min() < 0.03
        reach = np.linalg.norm(p[dec.labels == j] - sk.heads[j], axis=1).max()
        assert np.linalg.norm(t - sk.heads[j]) > 0.9 * reach
    # the dict form is a valid tree for the rig writers
    tree = joint_tree(sk.as_dict())
    assert tree.root == sk.root and len(tree.order) == 4


def test_star_skeleton_roots_at_the_body():
    shape, lab = limb_star(4)
    dec = decompose(shape, n_parts=5, n_modes=60)
    sk = dec.skeleton
    body = np.bincount(dec.labels[lab == 0], minlength=5).argmax()
    assert sk.root == body
    limbs = np.arange(5) != body  # each limb hangs from the body, or from its root in the body
    assert (sk.part_of[sk.parents[:5][limbs]] == body).all()
    assert (sk.part_of[5:] == body).all() and (sk.parents[5:] == body).all()


def test_two_pieces_have_a_root_each():
    p, f, _ = capsule_chain(2)
    q = p + np.array([0.0, 5.0, 0.0])
    shape = Shape(np.vstack([p, q]), np.vstack([f, f + len(p)]))
    dec = decompose(shape, n_parts=4, n_modes=40)
    sk = dec.skeleton
    assert (sk.parents < 0).sum() == 2 and sk.root == sk.roots[0]
    assert joint_tree(sk.as_dict()).roots == sk.roots  # a forest: no bone from one piece to the other


def test_rotating_a_bone_moves_its_limb_and_those_below_rigidly(chain4):
    from modalparts.rigging.skinning import bone_transforms, pose_vertices

    p, f, lab, dec = chain4
    sk = dec.skeleton
    # a joint with a child: the inner segment of the chain's longer side
    j = next(int(k) for k in range(4) if sk.parents[k] >= 0 and (sk.parents == k).any())
    below = [j, *np.flatnonzero(sk.parents == j).tolist()]
    w = dec.skin_weights.astype(np.float64)
    posed = pose_vertices(p, w, bone_transforms(sk.as_dict(), [(j, np.array([0.0, 0.0, 1.0]), 50.0)]))
    inside = w[:, below].sum(axis=1) >= 1 - 1e-6
    outside = w[:, below].sum(axis=1) <= 1e-6
    assert inside.sum() > 0.3 * len(p) and outside.sum() > 0.3 * len(p)
    moved = np.linalg.norm(posed - p, axis=1)
    assert moved[outside].max() < 1e-9 and np.median(moved[inside]) > 0.1
    # the limb and the parts below it move as one rigid body
    q = np.flatnonzero(inside)[::7]
    d0 = np.linalg.norm(p[q][:, None] - p[q][None], axis=2)
    d1 = np.linalg.norm(posed[q][:, None] - posed[q][None], axis=2)
    np.testing.assert_allclose(d1, d0, atol=1e-5)
