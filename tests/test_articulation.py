import numpy as np

from modalparts import arap_operators, articulation, neighborhood

from shapes import capsule_chain


def test_articulated_field_outweighs_an_evenly_spread_one():
    p, f, lab = capsule_chain(2)
    ops = arap_operators(p, neighborhood(p, f))
    # an articulated field: the second segment rotates rigidly about the joint
    joint = np.array([1.0, 0.0, 0.0])
    hinge = np.zeros_like(p)
    m = lab == 1
    hinge[m] = np.cross([0.0, 0.0, 1.0], p[m] - joint)
    # an evenly spread one: a smooth bend along the whole chain
    s = p[:, 0]
    bend = np.column_stack([np.zeros_like(s), 0.3 * s**2, np.zeros_like(s)])
    U = np.column_stack([hinge.ravel(), bend.ravel()])
    U /= np.linalg.norm(U, axis=0)
    a, E = articulation(ops, U)
    assert a.min() == 1.0
    assert a[0] > a[1]
    # the hinge's energy sits at the joint
    near = np.abs(p[:, 0] - 1.0) < 0.15
    assert E[near, 0].sum() > 0.8 * E[:, 0].sum()


def test_eigen_groups_and_group_end():
    from modalparts.analysis.articulation import eigen_groups, group_end

    v = np.array([1.0, 2.0, 2.0 * (1 + 1e-12), 3.0, 4.0, 4.0, 4.0 * (1 + 1e-9)])
    assert eigen_groups(v).tolist() == [0, 1, 1, 2, 3, 3, 3]
    assert eigen_groups(np.array([1.0, 1.001])).tolist() == [0, 1]  # distinct, however close the mirror legs
    assert [group_end(v, n) for n in range(8)] == [0, 1, 3, 3, 4, 7, 7, 7]


def test_articulation_of_a_degenerate_eigenspace_ignores_its_basis():
    """A straight capsule is round: its bending modes come in pairs of equal eigenvalue,
    and within a pair the solver's basis is arbitrary. Turned by 35 degrees inside
    each pair, the modes give other per-mode weights, but with their eigenvalues the
    same weights and the same weighted rigidity (Eq. 11)."""
    from modalparts import arap_hessian, compute_modes
    from modalparts.analysis.articulation import eigen_groups, weighted_rigidity

    p, f, _ = capsule_chain(1, bend=0.0)
    W = neighborhood(p, f)
    ops = arap_operators(p, W)
    modes = compute_modes(arap_hessian(p, W, ops=ops), n_modes=12, points=p)
    g = eigen_groups(modes.values)
    pairs = [np.flatnonzero(g == k) for k in range(g[-1] + 1) if (g == k).sum() == 2]
    assert len(pairs) >= 3  # the capsule's bending and other modes pair up
    t = np.deg2rad(35.0)
    R = np.array([[np.cos(t), -np.sin(t)], [np.sin(t), np.cos(t)]])
    U2 = modes.vectors.copy()
    for idx in pairs:
        U2[:, idx] = modes.vectors[:, idx] @ R
    a1, E1 = articulation(ops, modes.vectors, values=modes.values)
    a2, E2 = articulation(ops, U2, values=modes.values)
    np.testing.assert_allclose(a2, a1, rtol=1e-6)
    np.testing.assert_allclose(weighted_rigidity(E2, a2), weighted_rigidity(E1, a1), rtol=1e-6, atol=1e-12)
    # per mode, without the eigenvalues, the turned basis weighs otherwise: a little, as the
    # capsule's 16-fold symmetry makes most directions in a pair alike, and enough to have
    # turned its decomposition from 1 part into 3 (test_pipeline)
    b1, _ = articulation(ops, modes.vectors)
    b2, _ = articulation(ops, U2)
    assert not np.allclose(b2, b1, rtol=1e-5)
