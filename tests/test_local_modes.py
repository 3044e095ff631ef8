import numpy as np

from modalparts.analysis.energy import arap_operators, local_rigidity
from modalparts.analysis.neighborhood import neighborhood
from modalparts.segmentation.local_modes import local_fields, part_forms

from shapes import capsule_chain


def _setup(n_fields=12):
    p, f, lab = capsule_chain(3, n_around=10, per_length=12)
    W = neighborhood(p, f)
    ops = arap_operators(p, W)
    U = np.linalg.qr(np.random.default_rng(0).normal(size=(3 * len(p), n_fields)))[0]
    return p, ops, U, lab


def test_part_forms_are_the_energy_of_each_part():
    p, ops, U, lab = _setup()
    labels = lab.copy()
    labels[::7] = -1  # unlabelled points belong to no part
    A, S = part_forms(ops, U, labels, 3)
    x = np.random.default_rng(1).normal(size=(U.shape[1], 4))
    E = local_rigidity(ops, U @ x)  # E_i per point, sum_i E_i = E
    Ux = (U @ x).reshape(len(p), 3, -1)
    for j in range(3):
        m = labels == j
        # u^T H_I u = 2 sum_{i in I} E_i(u), u^T S_I u = sum_{i in I} |u_i|^2
        np.testing.assert_allclose(np.einsum("kc,kl,lc->c", x, A[j], x), 2 * E[m].sum(axis=0), rtol=1e-9)
        np.testing.assert_allclose(np.einsum("kc,kl,lc->c", x, S[j], x), (Ux[m] ** 2).sum(axis=(0, 1)), rtol=1e-12)


def test_local_fields_are_s_orthonormal_and_sorted():
    p, ops, U, lab = _setup()
    A, S = part_forms(ops, U, lab, 3)
    region = lab <= 1
    lf = local_fields(ops, U, region, A[0] + A[1], S[0] + S[1])
    assert np.all(np.diff(lf.kappa) >= 0) and lf.kappa[0] > 0
    Z = lf.fields.reshape(len(p), 3, -1)[region].reshape(-1, lf.fields.shape[1])
    np.testing.assert_allclose(Z.T @ Z, np.eye(Z.shape[1]), atol=1e-8)
    # Rayleigh quotients on the region are the kappas
    E = local_rigidity(ops, lf.fields)[region].sum(axis=0)
    np.testing.assert_allclose(2 * E, lf.kappa, rtol=1e-7)


def test_local_rigidity_on_a_mask_matches_the_full_evaluation():
    p, ops, U, lab = _setup()
    m = lab == 1
    full = local_rigidity(ops, U)
    part = local_rigidity(ops, U, mask=m)
    np.testing.assert_allclose(part[m], full[m], rtol=1e-12, atol=1e-300)
    assert not part[~m].any()


def test_update_forms_matches_a_fresh_computation():
    from modalparts.segmentation.local_modes import update_forms

    p, ops, U, lab = _setup()
    A, S = part_forms(ops, U, lab, 3)
    new = lab.copy()
    rng = np.random.default_rng(2)
    flip = rng.choice(len(lab), 25, replace=False)
    new[flip] = (new[flip] + 1) % 3
    new[flip[:5]] = 3  # points to a new part
    assert (new != lab).mean() < 0.3  # the incremental path
    A2, S2 = update_forms(ops, U, A, S, lab, new)
    A3, S3 = part_forms(ops, U, new, 4)
    np.testing.assert_allclose(A2, A3, atol=1e-10 * np.abs(A3).max())
    np.testing.assert_allclose(S2, S3, atol=1e-10 * np.abs(S3).max())


def test_region_fields_cover_the_region_and_its_neighbours_only():
    from modalparts.segmentation.local_modes import reduced_eigenproblem, region_fields

    p, ops, U, lab = _setup()
    A, S = part_forms(ops, U, lab, 3)
    for region, parts in ((lab == 1, [1]), (lab <= 1, [0, 1])):  # a third of the shape, two thirds
        kappa, X = reduced_eigenproblem(A[parts].sum(0), S[parts].sum(0))
        Z = region_fields(ops, U, region, X).reshape(len(p), 3, -1)
        full = (U @ X).reshape(len(p), 3, -1)
        reach = region.copy()
        reach[ops.cols[region[ops.rows]]] = True
        assert region.sum() < reach.sum() < len(p)  # the one-ring outside the region is kept
        np.testing.assert_allclose(Z[reach], full[reach], rtol=1e-12, atol=1e-14)
        assert not Z[~reach].any()
        # what the fields' rigidity on the region reads is unchanged
        np.testing.assert_allclose(local_rigidity(ops, Z.reshape(3 * len(p), -1), mask=region)[region],
                                   local_rigidity(ops, full.reshape(3 * len(p), -1), mask=region)[region],
                                   rtol=1e-9)
        # the eigenvalues alone are the same
        np.testing.assert_allclose(reduced_eigenproblem(A[parts].sum(0), S[parts].sum(0), vectors=False), kappa,
                                   rtol=1e-10)
        # the fields everywhere, when asked for
        lf = local_fields(ops, U, region, A[parts].sum(0), S[parts].sum(0), everywhere=True)
        np.testing.assert_allclose(np.abs(lf.fields), np.abs(full.reshape(3 * len(p), -1)), rtol=1e-8, atol=1e-12)
