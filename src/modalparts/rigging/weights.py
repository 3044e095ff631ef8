"""Association weights (Sec. 7.1, Eq. 15).

For every point ``p_i`` its neighbouring parts ``G(p_i)`` are the parts whose
support (Sec. 6.2) contains it, together with its own part. For each distinct
group ``G`` the fields ``z_k`` locally optimized for the union of its parts
(Sec. 6.1, Eq. 13) are computed, and for every part ``P_j`` of the group the
linearized rigid motion ``T^{z_k}_{K_j}`` of its kernel. The weights minimize

    Eq. 15:  sum_k | p_i + z_ik - sum_j w_j T^{z_k}_{K_j}(p_i) |^2
             subject to  w_j >= 0,  sum_j w_j = 1,

which, with the partition of unity, is ``| z_i - sum_j w_j t_ij |^2`` with
``t_ij = cbar_jk + c_jk x p_i`` the displacement the kernel's motion gives the
point. Each point's problem has at most a handful of unknowns, so it is solved
exactly and for all points at once: the equality-constrained minimum on every
subset of the group (one small KKT system per subset, batched), the best
subset whose weights are all non-negative. Then Laplacian smoothing along the
neighbourhood graph, rows renormalized. The paper's "few steps" are in units
of the mesh's edges; here the number of steps follows the resolution so that
the blend zone is `blend` (1.5%) of the diagonal wide at any vertex count.
Once the skeleton is known, :func:`neck_blend` widens each joint's blend zone
to its neck's width (docs/DESIGN.md, "Blend zones as wide as the neck").

Choices the paper leaves open: the kernel motion is the least-squares fit
over the kernel (the paper's min-max fit would need a linear program per part
and field; the least-squares one is what Sec. 5 uses everywhere); the fields
are the group's ``n_fields`` lowest ones (default 20, those of the clustering),
unweighted as in Eq. 15; a part with an empty kernel uses all its points.
"""

from __future__ import annotations

import itertools
import logging

import numpy as np
import scipy.sparse as sp

from ..analysis.energy import ArapOperators
from ..analysis.rigid_fit import fit_data, fit_parts
from ..segmentation.boundary import Supports
from ..segmentation.local_modes import local_fields, part_forms
from .skinning import _breadth_first

__all__ = ["association_weights", "heat_diffuse", "neck_blend", "simplex_least_squares", "smooth_weights"]

log = logging.getLogger(__name__)


def simplex_least_squares(Q: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Minimize ``w^T Q w - 2 q^T w`` over ``w >= 0, sum w = 1``, for many small problems at once.

    Parameters
    ----------
    Q : (M, g, g) float64   symmetric positive semi-definite
    q : (M, g) float64

    Returns
    -------
    (M, g) float64   the exact minimizers (every active set is tried; ``g`` up to ~8).

    Examples
    --------
    >>> import numpy as np
    >>> w = simplex_least_squares(np.eye(2)[None], np.array([[1.0, 0.0]]))
    >>> np.round(w, 6).tolist()
    [[1.0, 0.0]]
    """
    Q = np.asarray(Q, np.float64)
    q = np.asarray(q, np.float64)
    M, g, _ = Q.shape
    scale = np.maximum(np.trace(Q, axis1=1, axis2=2) / max(g, 1), 1e-300)
    best = np.full((M, g), 1.0 / g)
    best_val = np.full(M, np.inf)
    for r in range(1, g + 1):
        for S in itertools.combinations(range(g), r):
            S = list(S)
            # KKT of min w^T Q_S w - 2 q_S^T w, 1^T w = 1 (a small ridge for singular Q_S)
            K = np.zeros((M, r + 1, r + 1))
            K[:, :r, :r] = Q[:, S][:, :, S] + (1e-12 * scale)[:, None, None] * np.eye(r)
            K[:, :r, r] = 1.0
            K[:, r, :r] = 1.0
            rhs = np.zeros((M, r + 1))
            rhs[:, :r] = q[:, S]
            rhs[:, r] = 1.0
            sol = np.linalg.solve(K, rhs[..., None])[..., 0]
            w = np.zeros((M, g))
            w[:, S] = sol[:, :r]
            ok = (w >= -1e-12).all(axis=1)
            val = np.einsum("mi,mij,mj->m", w, Q, w) - 2.0 * np.einsum("mi,mi->m", q, w)
            better = ok & (val < best_val - 1e-15 * scale)
            best[better] = np.maximum(w[better], 0.0)
            best_val[better] = val[better]
    return best / best.sum(axis=1, keepdims=True)


def smooth_weights(weights: np.ndarray, graph: sp.spmatrix, *, steps: int = 3, alpha: float = 0.5) -> np.ndarray:
    """A few steps of Laplacian smoothing ``w <- (1 - alpha) w + alpha mean_{j in N_i} w_j``, rows renormalized."""
    P = _walk(graph)
    w = np.asarray(weights, np.float64)
    for _ in range(steps):
        w = (1.0 - alpha) * w + alpha * (P @ w)
        w /= w.sum(axis=1, keepdims=True)
    return w


def _walk(graph: sp.spmatrix) -> sp.csr_matrix:
    """The random walk's matrix on `graph`'s edges, ``P = D^-1 A`` (A binary)."""
    A = sp.csr_matrix(graph, copy=True)
    A.data[:] = 1.0
    deg = np.asarray(A.sum(axis=1)).ravel()
    return sp.diags(1.0 / np.maximum(deg, 1.0)) @ A


def heat_diffuse(values: np.ndarray, graph: sp.spmatrix, times: np.ndarray, *, tol: float = 1e-7) -> np.ndarray:
    """Each column of `values` ``(N, J)`` diffused along `graph` for its own time `times` ``(J,)``:
    ``exp(-t_j (I - P)) v_j`` with ``P`` the random walk, a walk of Poisson(t_j) steps.

    Evaluated as a Chebyshev series in ``P`` (whose spectrum lies in [-1, 1]), its coefficients
    ``2 I_k(t) e^(-t)``; the terms shared by all columns, each with its own coefficients. Its length
    grows as ``sqrt(t)`` where explicit steps need ``t`` of them; terms are kept while a coefficient
    is above `tol`.
    """
    from scipy.special import ive

    V = np.asarray(values, np.float64)
    t = np.asarray(times, np.float64)
    n_terms = 1
    while (ive(n_terms, t) > tol).any():
        n_terms += 1
    P = _walk(graph)
    prev, cur = V, P @ V
    out = ive(0, t) * prev + 2.0 * ive(1, t) * cur
    for k in range(2, n_terms):
        prev, cur = cur, 2.0 * (P @ cur) - prev
        out += 2.0 * ive(k, t) * cur
    return out


def association_weights(
    ops: ArapOperators,
    points: np.ndarray,
    U: np.ndarray,
    labels: np.ndarray,
    supports: Supports,
    graph: sp.spmatrix,
    *,
    n_fields: int = 20,
    blend: float = 0.015,
    max_group: int = 6,
    forms: tuple[np.ndarray, np.ndarray] | None = None,
) -> np.ndarray:
    """Weights ``w(P_j, p_i)`` of Eq. 15, smoothed: ``(N, J)``, rows >= 0 summing to 1.

    Parameters
    ----------
    ops : ArapOperators
    points : (N, 3) float64
    U : (3N, K) float64   the global modes
    labels : (N,) int64   the decomposition, parts 0..J-1
    supports : Supports   kernels and supports of these parts
        (:func:`modalparts.segmentation.boundary.kernels_and_supports`)
    graph : (N, N) sparse   the neighbourhood graph (for the smoothing)
    n_fields : int, default=20   locally optimized fields per group
    blend : float, default=0.015   width of the Laplacian smoothing, as a fraction of the
        bounding-box diagonal: the steps are chosen so that a random walk along the graph
        spreads by this much (``steps = 2 (blend diag)^2 / (alpha h^2)``, ``h`` the mean edge
        length, ``alpha = 1/2``), so the blend zones have the same size at any resolution;
        0 skips the smoothing
    max_group : int, default=6   a point's group keeps at most this many parts (its own
        and the others of lowest id), which bounds the exact solve
    forms : (A, S) or None   :func:`modalparts.segmentation.local_modes.part_forms` of `labels`, if known
    """
    labels = np.asarray(labels)
    n = len(labels)
    J = int(labels.max()) + 1
    member = np.asarray(supports.support, bool).copy()
    member[np.arange(n), labels] = True
    if max_group:
        # a point in more supports keeps its own part and the others of lowest id (rare: where many parts meet)
        others = member.copy()
        others[np.arange(n), labels] = False
        member &= (np.cumsum(others, axis=1) <= max_group - 1) | ~others
    W = np.zeros((n, J))
    W[np.arange(n), labels] = 1.0
    groups, inverse = np.unique(member, axis=0, return_inverse=True)
    inverse = inverse.ravel()
    multi = np.flatnonzero(groups.sum(axis=1) >= 2)
    if len(multi):
        A, S = part_forms(ops, U, labels, J) if forms is None else forms
    for gi in multi:
        parts = np.flatnonzero(groups[gi])
        pts = np.flatnonzero(inverse == gi)
        w = _group_weights(ops, points, U, labels, supports.kernel, parts, pts, A, S, n_fields)
        if w is not None:
            W[pts] = 0.0
            W[np.ix_(pts, parts)] = w
    if blend > 0:
        h = float(np.linalg.norm(ops.d, axis=1).mean())
        diag = float(np.linalg.norm(np.ptp(points, axis=0)))
        steps = int(np.clip(round(2.0 * (blend * diag) ** 2 / (0.5 * h * h)), 1, 400))
        W = smooth_weights(W, graph, steps=steps, alpha=0.5)
    log.debug("weights: %d groups, %d points shared", len(multi), int(np.isin(inverse, multi).sum()))
    return W


#: the neck blend drops weights below this
MIN_WEIGHT = 1e-3

#: the standard normal's 90% quantile: a diffused step rises from 10% to 90% over 2 ZONE_Z spreads
ZONE_Z = 1.2816


def neck_blend(weights: np.ndarray, labels: np.ndarray, parents: np.ndarray, graph: sp.spmatrix,
               widths: np.ndarray, h: float, parts: np.ndarray | None = None) -> np.ndarray:
    """Weights whose blend zone at each joint is as wide as the joint's neck: ``(N, J)``, rows >= 0
    summing to 1.

    For every joint ``j`` the weight of its subtree ``S_j`` (its column and its descendants') is
    diffused along `graph` (:func:`heat_diffuse`) until the zone where it rises from 10% to 90%
    is as wide as the neck, ``2 r_j`` with ``r_j`` the median of `widths` (the local thickness,
    a radius) on the boundary between its region and its parent's, so that a thigh swings the
    flank above it while a knee blends over the knee alone. A step diffused to a spread ``s``
    rises from 10% to 90% over ``2 z s`` (`ZONE_Z`, the normal's 90% quantile), so
    ``s_j = r_j / z``; a walk of Poisson(t) steps along a surface's edges of mean length `h`
    spreads by ``h sqrt(t / 2)``, so ``t_j = 2 (s_j / h)^2``. The subtrees are then nested again
    (a child's at most its parent's, siblings together at most theirs) and the weights are their differences,
    ``w_j = S_j - sum_{children c} S_c``, those below `MIN_WEIGHT` dropped (docs/DESIGN.md, "Blend
    zones as wide as the neck"). A subtree weighs only on the regions of its own chain (:func:`_on_chain`):
    where siblings touch, each point moves with its own.

    Parameters
    ----------
    weights : (N, J) float   association weights, a column per joint (rows sum to 1)
    labels : (N,) int   each point's joint region, 0..J-1
    parents : (J,) int   the skeleton's parent of each joint, -1 for a root
    graph : (N, N) sparse   the neighbourhood graph
    widths : (N,) float   the local thickness (medial radius), in the points' units
    h : float   the graph's mean edge length
    parts : (J,) int or None   the part of each joint (:class:`~modalparts.rigging.skeleton.Skeleton`'s
        ``parts``; default: each joint its own part)
    """
    W = np.asarray(weights, np.float64)
    parents = np.asarray(parents, np.int64)
    J = W.shape[1]
    roots = tuple(np.flatnonzero(parents < 0).tolist())
    order = _breadth_first(roots, [np.flatnonzero(parents == j).tolist() for j in range(J)])
    S = W.copy()
    for j in order[::-1]:  # children before parents: each column becomes its subtree's weight
        if parents[j] >= 0:
            S[:, parents[j]] += S[:, j]
    r = _neck_widths(labels, parents, graph, widths)
    if not r.max(initial=0.0) > 0 or not h > 0:
        return W
    S = heat_diffuse(S, graph, 2.0 * (r / (ZONE_Z * h)) ** 2)
    S *= _on_chain(parents, order, parts)[labels]
    for p in order:  # parents before children: nest the subtrees again
        kids = np.flatnonzero(parents == p)
        if len(kids):
            S[:, kids] = np.minimum(S[:, kids], S[:, [p]])
            over = S[:, kids].sum(axis=1) / np.maximum(S[:, p], 1e-300)
            S[:, kids] /= np.maximum(over, 1.0)[:, None]
    out = S.copy()
    for j in range(J):
        if parents[j] >= 0:
            out[:, parents[j]] -= S[:, j]
    out[out < MIN_WEIGHT] = 0.0  # the diffusion's far tails: a point away from the joint keeps its bones alone
    return out / np.maximum(out.sum(axis=1, keepdims=True), 1e-300)


def _on_chain(parents: np.ndarray, order: list, parts: np.ndarray | None = None) -> np.ndarray:
    """``(J, J)`` bool: whether joint ``j``'s subtree may weigh on the points of region ``r``:
    the part of ``j`` is the part of ``r``, one of its ancestors or one of its descendants in the
    tree of the parts (`parts` ``(J,)``: the part of each joint, default each its own; a part's
    limb roots are joints of that part). Sibling parts (two legs touching at a crotch, an arm
    against the flank of a sibling) move independently, and a point weighted between them is
    dragged half-way when they part."""
    J = len(parents)
    up = np.eye(J, dtype=bool)  # up[r, j]: j is r or an ancestor of r
    for j in order:  # parents before children
        if parents[j] >= 0:
            up[j] |= up[parents[j]]
    Q = np.eye(J) if parts is None else np.eye(int(np.max(parts)) + 1)[np.asarray(parts, np.int64)]
    above = (Q.T @ up @ Q) > 0  # part a has a joint below one of part b
    return (Q @ (above | above.T) @ Q.T) > 0


def _neck_widths(labels: np.ndarray, parents: np.ndarray, graph: sp.spmatrix, widths: np.ndarray) -> np.ndarray:
    """Per joint the median of `widths` at both ends of the graph edges between its region and its
    parent's: ``(J,)``, 0 for a root or a joint whose region does not touch its parent's."""
    g = sp.coo_matrix(graph)
    a, b = labels[g.row], labels[g.col]
    child = np.where(parents[a] == b, a, np.where(parents[b] == a, b, -1))
    keep = child >= 0
    r = np.zeros(len(parents))
    if keep.any():
        vals = np.asarray(widths, np.float64)[g.row[keep]]
        who = child[keep]
        for j in np.unique(who):
            r[j] = float(np.median(vals[who == j]))
    return r


def _group_weights(ops, points, U, labels, kernel, parts, pts, A, S, n_fields):
    """Eq. 15 at the points `pts` of one group of parts `parts`: the group's locally optimized
    fields, each part's kernel motion under them, the simplex least squares; ``(len(pts),
    len(parts))``, or None when the group has no non-rigid field."""
    n = len(labels)
    region = np.isin(labels, parts)
    lf = local_fields(ops, U, region, A[parts].sum(0), S[parts].sum(0), n_fields=n_fields, with_articulation=False)
    if len(lf.kappa) == 0:
        return None
    K = lf.fields.shape[1]
    Z3 = lf.fields.reshape(n, 3, K)
    idx = np.flatnonzero(region)
    data = fit_data(points[idx], Z3[idx].reshape(-1, K), np.ones(K))
    # each part's kernel (all of the part if its kernel is empty)
    kl = np.full(len(idx), -1, np.int64)
    for k, j in enumerate(parts):
        kern = (labels[idx] == j) & (kernel[idx] == j)
        if not kern.any():
            kern = labels[idx] == j
        kl[kern] = k
    X = fit_parts(data, kl, len(parts))  # (g, 6, K): cbar, c per field
    # displacement of the group's points under each kernel motion: t = cbar + c x p
    P = data.P[np.searchsorted(idx, pts)]  # the fit's own coordinates (a point's group holds its part)
    cbar, c = X[:, :3], X[:, 3:]  # (g, 3, K)
    T = cbar[None] + np.cross(c[None].transpose(0, 1, 3, 2), P[:, None, None, :]).transpose(0, 1, 3, 2)
    z = Z3[pts]  # (m, 3, K)
    Q = np.einsum("mjak,mlak->mjl", T, T)
    q = np.einsum("mjak,mak->mj", T, z)
    return simplex_least_squares(Q, q)
