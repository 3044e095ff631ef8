"""Modal analysis (Sec. 4): the lowest non-trivial eigenmodes of the Hessian.

The rigid motions are removed exactly, not by asking the eigensolver for 6
extra vectors and throwing them away: for every connected component of the
neighbourhood graph we build its 6 linearized rigid motions (3 translations,
3 infinitesimal rotations about the component's centroid), orthonormalize
them (a degenerate component, e.g. collinear points, has fewer), and run the
shift-invert Lanczos iteration (ARPACK) on ``P (H - sigma I)^-1 P`` with
``P`` the projector onto their orthogonal complement. Rigid motions are then
eigenvectors of the iteration operator with eigenvalue 0 and are never
found; every returned mode is orthogonal to the rigid motions of every
component. With several components the spectrum is the union of theirs, so
the lowest modes go to the components that deform most easily, usually the
largest.

The factorization of ``H - sigma I`` (sigma < 0 makes it positive definite)
is CHOLMOD's when scikit-sparse is installed (the ``cholmod`` extra) and
SuperLU's with the minimum-degree ordering on ``A^T + A`` otherwise, and
the factorization, its solves and ARPACK run on one BLAS thread (docs/DESIGN.md, "The eigensolver",
"One BLAS thread").
"""

from __future__ import annotations

import logging
import time
import warnings
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.sparse import csgraph
from threadpoolctl import threadpool_limits

from ..errors import InputError, SolverError, check_int
from .articulation import DEGENERATE_RTOL, eigen_groups

__all__ = ["Modes", "compute_modes", "lowest_first", "rigid_motions", "factorize", "available_backends"]

log = logging.getLogger(__name__)
LOOK_BLOCK = 8  # vectors in the search for missed eigenpairs (modes._lowest_left)
DENSE_LIMIT = 1800  # unknowns up to which a dense eigendecomposition is used
DENSE_MAX = 6000  # ... and up to which it is used when most of the modes are asked for


@dataclass(frozen=True, eq=False)
class Modes:
    """Eigenpairs of the Hessian without its rigid null space.

    Attributes
    ----------
    values : (K,) float64
        Eigenvalues, ascending.
    vectors : (3N, K) float64
        Orthonormal eigenvectors, DOF order ``x0, y0, z0, x1, ...``.
    residuals : (K,) float64
        ``|H v_k - lambda_k v_k|``.
    norm : float
        Spectral norm of H (estimated), the scale of the residuals.
    n_components : int
        Connected components of the neighbourhood graph.
    nullity : int
        Dimension of the removed rigid null space.
    backend : str
        ``"dense"``, ``"cholmod"`` or ``"splu"``.
    seconds : float
    """

    values: np.ndarray
    vectors: np.ndarray
    residuals: np.ndarray
    norm: float
    n_components: int
    nullity: int
    backend: str
    seconds: float

    @property
    def n_modes(self) -> int:
        return len(self.values)

    def field(self, k: int) -> np.ndarray:
        """Mode `k` as per-point displacements ``(N, 3)``."""
        return self.vectors[:, k].reshape(-1, 3)


def _sparsity_graph(H: sp.spmatrix) -> sp.csr_matrix:
    n = H.shape[0] // 3
    c = sp.coo_matrix(H)
    return sp.csr_matrix((np.ones(len(c.row)), (c.row // 3, c.col // 3)), shape=(n, n))


def rigid_motions(points: np.ndarray, labels: np.ndarray, *, tol: float = 1e-8) -> np.ndarray:
    """Orthonormal basis ``(3N, r)`` of the linearized rigid motions of every
    component (``labels`` gives each point's component). Each component's
    offsets from its centroid are divided by their RMS length first, so that
    rotations and translations weigh alike at any scale (docs/DESIGN.md, "The
    rigid motions projected out, at any scale")."""
    points = np.asarray(points, dtype=np.float64)
    n = len(points)
    blocks = []
    for c in np.unique(labels):
        idx = np.flatnonzero(labels == c)
        q = points[idx] - points[idx].mean(axis=0)
        rms = float(np.sqrt((q**2).sum(axis=1).mean()))
        q = q / rms if rms > 0 else q
        basis = np.zeros((len(idx), 3, 6))
        basis[:, 0, 0] = basis[:, 1, 1] = basis[:, 2, 2] = 1.0
        for a in range(3):  # rotation about axis e_a: e_a x q
            e = np.zeros(3)
            e[a] = 1.0
            basis[:, :, 3 + a] = np.cross(e, q)
        B = basis.reshape(3 * len(idx), 6)
        u, s, _ = np.linalg.svd(B, full_matrices=False)
        u = u[:, s > tol * s[0]]
        full = np.zeros((3 * n, u.shape[1]))
        dof = (3 * idx[:, None] + np.arange(3)).ravel()
        full[dof] = u
        blocks.append(full)
    return np.hstack(blocks)


def available_backends() -> list[str]:
    """Sparse factorization backends that can be used here, fastest first."""
    out = []
    try:
        import sksparse.cholmod  # noqa: F401

        out.append("cholmod")
    except ImportError:
        pass
    out.append("splu")
    return out


def factorize(A: sp.spmatrix, backend: str = "auto"):
    """A solve function ``x = f(b)`` for the symmetric positive definite `A`."""
    if backend == "auto":
        backend = available_backends()[0]
    if backend == "cholmod":
        try:
            from sksparse.cholmod import CholmodError, cholesky
        except ImportError:
            raise InputError("backend 'cholmod' needs scikit-sparse (pip install modalparts[cholmod])") from None
        try:
            factor = cholesky(sp.csc_matrix(A))
        except CholmodError as exc:
            raise SolverError(f"CHOLMOD factorization failed: {exc}") from None
        return factor, backend
    if backend == "splu":
        try:
            # A is symmetric positive definite: no pivoting, symmetric mode (docs/DESIGN.md, "The eigensolver")
            lu = spla.splu(
                sp.csc_matrix(A), permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0, options={"SymmetricMode": True}
            )
        except RuntimeError as exc:
            raise SolverError(f"SuperLU factorization failed: {exc}") from None
        return lu.solve, backend
    raise InputError(f"unknown backend {backend!r}; choose 'auto', 'cholmod' or 'splu'")


def _imported(backend: str) -> str:
    """`backend` resolved (``"auto"``: the fastest available) with its module imported, so that a
    BLAS limit entered afterwards sees the BLAS it loads: CHOLMOD's system OpenBLAS, loaded at the
    first import of scikit-sparse, was left multi-threaded in a process's first factorization only,
    whose rounding then differed from every later one's (docs/DESIGN.md, "Reproducible in a process")."""
    if backend not in ("auto", "cholmod"):
        return backend
    found = available_backends()  # imports scikit-sparse where it is installed (factorize says if missing)
    return found[0] if backend == "auto" else backend


def _lanczos(H, shift, solve, B, k, rng, tol):
    """The `k` eigenpairs of `H` nearest `shift` orthogonal to the orthonormal
    columns `B`: ARPACK's shift-invert Lanczos on ``P (H - shift I)^-1 P``,
    ``P`` the projector onto the complement of `B`, whose range ``solve`` inverts."""
    dim = H.shape[0]

    def opinv(x):
        x = x - B @ (B.T @ x)
        y = solve(x)
        return y - B @ (B.T @ y)

    op = spla.LinearOperator((dim, dim), matvec=opinv, dtype=np.float64)
    v0 = rng.standard_normal(dim)
    v0 -= B @ (B.T @ v0)
    ncv = min(dim - B.shape[1], max(2 * k + 1, 20))
    try:
        return spla.eigsh(H, k=k, sigma=shift, which="LM", OPinv=op, v0=v0, ncv=ncv, tol=tol)
    except spla.ArpackNoConvergence as exc:
        raise SolverError(f"the eigensolver did not converge: {exc}") from None
    except spla.ArpackError as exc:
        raise SolverError(f"the eigensolver failed: {exc}") from None


def _lowest_left(H, solve, B, rng, scale, *, block=LOOK_BLOCK, maxiter=12) -> float:
    """The lowest eigenvalue of `H` orthogonal to the columns of `B` (orthonormal,
    spanning eigenvectors of `H`), to residuals of ``1e-4 scale``: LOBPCG on that complement
    with `block` random vectors and the factorization's solve as its
    preconditioner (an exact inverse, so it converges in a few iterations
    whatever the spread of the spectrum; the block makes the rate that of the
    ``block + 1``-th value left, not of the second). Ritz values bound
    eigenvalues from above, so a value it returns below another is a certain one."""
    dim = H.shape[0]
    X = rng.standard_normal((dim, block))
    M = spla.LinearOperator((dim, dim), matvec=solve, matmat=solve, dtype=np.float64)
    with warnings.catch_warnings():  # an unconverged run still returns its Ritz values, upper bounds
        warnings.simplefilter("ignore")
        lam = spla.lobpcg(H, X, M=M, Y=B, largest=False, maxiter=maxiter, tol=1e-4 * scale)[0]
    return float(np.min(lam))


def may_be_degenerate(points: np.ndarray, comp: np.ndarray, n_comp: int, *, rtol: float = 1e-3) -> bool:
    """Whether the Hessian of a shape can have a degenerate eigenspace that is no accident:
    when it has several pieces (identical pieces share every eigenvalue), or two of
    its principal moments (the eigenvalues of the points' covariance) agree within
    `rtol` of the largest. A degenerate eigenspace comes from a symmetry whose group
    has an irreducible representation of dimension 2 or more, which takes a
    rotation of order 3 or more; such a rotation makes the covariance round about
    its axis. Mirror symmetries alone (a cow, a horse) have 1-dimensional ones only."""
    if n_comp > 1:
        return True
    w = np.linalg.eigvalsh(np.cov(np.asarray(points, np.float64).T))
    return bool((np.diff(w) <= rtol * max(w[-1], 1e-300)).any())


def _missed_partners(H, shift, solve, Z, vals, vecs, rng, tol, *, check=4, rounds=4):
    """Add the eigenpairs that Lanczos missed below the largest value found.

    From one start vector, a Lanczos iteration sees one direction of each
    degenerate eigenspace in exact arithmetic; the others enter only through
    rounding, and ARPACK may stop before they do (docs/DESIGN.md, "Degenerate
    eigenspaces taken whole"). So the complement of what was found is looked
    at: LOBPCG for its lowest value (:func:`_lowest_left`). When that is below
    the largest eigenspace found, Lanczos runs there for `check` values, those
    below replace the largest, and the look is repeated, at most `rounds` times
    (a warning if that was not enough). `Z` ``(3N, r)`` are the rigid motions,
    `vals` ``(k,)`` and `vecs` ``(3N, k)`` the eigenpairs found; returns them
    with the missed ones in place of the largest.
    """
    k = len(vals)
    for _ in range(rounds):
        order = np.argsort(vals)
        vals, vecs = vals[order], vecs[:, order]
        B = np.hstack([Z, vecs])
        left = H.shape[0] - B.shape[1]  # the dimension of the complement
        n_check = min(check, left - 1)
        if n_check < 1:
            return vals, vecs
        # LOBPCG needs room for its 3 blocks (scipy solves a small complement densely, without
        # constraints); there, Lanczos looks at once
        if left > 10 * LOOK_BLOCK and _lowest_left(H, solve, B, rng, vals[-1]) >= vals[-1] * (1 - DEGENERATE_RTOL):
            return vals, vecs
        try:
            more, more_vecs = _lanczos(H, shift, solve, B, n_check, rng, tol)
        except SolverError:
            log.warning("modes: the search for missed modes did not converge; the modes found are kept")
            return vals, vecs
        # a partner of the largest value found lies past the cut (whole_eigenspaces' concern):
        # only values below the largest eigenspace found are missed partners
        lower = more < vals[-1] * (1 - DEGENERATE_RTOL)
        if not lower.any():
            return vals, vecs
        log.info("modes: %d missed eigenpair(s) found", int(lower.sum()))
        vals = np.concatenate([vals, more[lower]])
        vecs = np.hstack([vecs, more_vecs[:, lower]])
        order = np.argsort(vals)[:k]
        vals, vecs = vals[order], vecs[:, order]
    log.warning("modes: %d rounds of search for missed modes did not finish; some may be missing", rounds)
    return vals, vecs


def whole_eigenspaces(values: np.ndarray, n: int) -> int:
    """How many of the ascending `values` to keep, at most `n`, so that the cut
    does not split a degenerate eigenspace (:func:`~modalparts.analysis.articulation.eigen_groups`):
    `n` when value ``n - 1`` and value ``n`` (the one after the cut, if given) differ,
    else the start of their eigenspace, unless that would keep nothing."""
    n = int(min(n, len(values)))
    if n == len(values):
        return n
    g = eigen_groups(values[: n + 1])
    if g[n - 1] != g[n]:
        return n
    start = int(np.searchsorted(g, g[n - 1], side="left"))
    return start if start > 0 else n


def _normalize_signs(V: np.ndarray) -> np.ndarray:
    """Make each column's largest-magnitude entry positive (deterministic signs)."""
    idx = np.argmax(np.abs(V.T), axis=1)  # rows of V.T are contiguous
    s = np.sign(V[idx, np.arange(V.shape[1])])
    s[s == 0] = 1.0
    return V * s


def _spectral_norm(H: sp.spmatrix, rng: np.random.Generator) -> float:
    x = rng.standard_normal(H.shape[0])
    lam = 0.0
    for _ in range(30):
        y = H @ x
        lam_new = float(np.linalg.norm(y))
        x = y / max(lam_new, 1e-300)
        if abs(lam_new - lam) <= 1e-3 * lam_new:
            break
        lam = lam_new
    return lam_new * 1.01  # power iteration underestimates; a small margin


def compute_modes(
    H: sp.spmatrix,
    n_modes: int = 100,
    *,
    points: np.ndarray | None = None,
    rng=0,
    backend: str = "auto",
    sigma: float | None = None,
    tol: float = 1e-6,
) -> Modes:
    """The lowest `n_modes` non-trivial eigenmodes of `H` (Sec. 4).

    Parameters
    ----------
    H : (3N, 3N) sparse
        Symmetric positive semi-definite Hessian (:func:`arap_hessian`).
    n_modes : int, default=100
        Number of modes (the paper's ``N_t``). Clipped, with a warning, to
        what a small shape has, and beyond 6000 unknowns to the half of them
        that ARPACK can hold. Fewer come back when mode `n_modes` shares a
        degenerate eigenspace with mode ``n_modes + 1`` (a round shape's
        pairs): the cut never splits an eigenspace, whose basis the solver
        picks arbitrarily, so that the span of the modes turns with the shape
        (one extra mode is computed to tell).
    points : (N, 3) float64
        Point positions, needed to build the rigid motions (`None` is an
        :class:`InputError`).
    rng : int or numpy.random.Generator, default=0
        Seeds the start vector of the iteration: same seed, same modes.
    backend : {"auto", "cholmod", "splu"}, default="auto"
    sigma : float or None, default=None
        Shift; ``None`` picks ``-1e-7 * |H|``.
    tol : float, default=1e-6
        Relative accuracy asked of ARPACK on the shift-inverted values
        ``nu = 1/(lambda - sigma)``. Since ``|H v - lambda v| <= |H - sigma I|
        |OP v - nu v| / nu``, the residuals come out below ``tol * |H|``, in
        practice near 1e-12 |H|.

    Returns
    -------
    Modes
    """
    return lowest_first(H, n_modes, None, points=points, rng=rng, backend=backend, sigma=sigma, tol=tol)[0]


def lowest_first(H: sp.spmatrix, n_modes: int, first: int | None, *, points: np.ndarray | None = None, rng=0,
                 backend: str = "auto", sigma: float | None = None, tol: float = 1e-6):
    """:func:`compute_modes` in two solves: the ``first + 2`` lowest modes now, the others
    when asked. Returns ``(low, rest)``: `low` a :class:`Modes` of those lowest (uncut, so
    a caller sees where their eigenspaces end) and ``rest()`` the :class:`Modes` of all
    `n_modes`, whose first columns are `low`'s (the same arrays), unless Lanczos missed one
    of them, which then sorts in among them. The second solve runs on the first's
    factorization, orthogonal to its vectors, so the two cost about one solve of all; what
    needs only the lowest modes (Sec. 5's clustering, driven by 20) runs in the meantime
    (the pipeline, on another core). ``rest()`` computes alike here or in a forked child (its
    own random stream, one BLAS thread). `rest` is None where the modes come in one solve,
    `low` then all of them: `first` None or not below `n_modes`, a shape solved densely, or
    one whose eigenspaces may be degenerate (:func:`may_be_degenerate`: its missed partners
    are looked for among all the modes at once)."""
    t0 = time.perf_counter()
    n_modes = check_int(n_modes, "n_modes", 1)
    rng = np.random.default_rng(rng)
    H, Z, comp, n_comp = _rigid_null_space(H, points)
    dim, nullity = H.shape[0], Z.shape[1]
    available = dim - nullity
    n_modes, dense = _solvable(n_modes, dim, available)
    hnorm = _spectral_norm(H, rng)
    n_solve = min(n_modes + 1, available)  # one more, to see the eigenspace at the cut
    n_low = None if first is None else check_int(first, "first", 1) + 2  # its eigenspace seen to end

    def finished(values, vectors, backend_used, keep, seconds):
        return _finished(H, values, vectors, keep, hnorm, n_comp, nullity, backend_used, seconds)

    if dense:
        values, vectors, backend_used = _dense_modes(H, Z, n_solve)
        return finished(values, vectors, backend_used, n_modes, time.perf_counter() - t0), None
    shift = -1e-7 * hnorm if sigma is None else float(sigma)
    degenerate = may_be_degenerate(points, comp, n_comp)
    if n_low is None or n_low >= n_solve or degenerate:
        values, vectors, backend_used = _sparse_modes(H, Z, n_solve, shift, backend, rng, tol, lambda: degenerate)
        return finished(values, vectors, backend_used, n_modes, time.perf_counter() - t0), None
    solve, backend_used = _factorized(H, shift, backend)
    with threadpool_limits(limits=1, user_api="blas"):  # ARPACK's own BLAS too
        values, vectors = _lanczos(H, shift, solve, Z, n_low, rng, tol)
    order = np.argsort(values, kind="stable")
    values, vectors = values[order], vectors[:, order]
    low = finished(values, vectors, backend_used, None, time.perf_counter() - t0)
    seed = int(rng.integers(2**63))  # drawn here: the same stream wherever rest() runs

    def rest() -> Modes:
        t = time.perf_counter()
        with threadpool_limits(limits=1, user_api="blas"):  # the same rounding in a child as here
            more, vecs = _lanczos(H, shift, solve, np.hstack([Z, vectors]), n_solve - n_low,
                                  np.random.default_rng(seed), tol)
        allv, allV = np.concatenate([values, more]), np.hstack([vectors, vecs])
        order = np.argsort(allv, kind="stable")
        return finished(allv[order], allV[:, order], backend_used, n_modes,
                        low.seconds + time.perf_counter() - t)

    return low, rest


def _finished(H, values, vectors, keep, hnorm, n_comp, nullity, backend_used, seconds) -> Modes:
    """The :class:`Modes` of ascending eigenpairs: the first `keep` (:func:`_cut_whole`; None: all),
    their signs fixed and their residuals measured."""
    if keep is None:
        vectors = _normalize_signs(np.ascontiguousarray(vectors))
    else:
        values, vectors = _cut_whole(values, vectors, keep)
    residuals = np.linalg.norm(H @ vectors - vectors * values, axis=0)
    log.info(
        "modes: %d in %.2f s (%s), lambda %.3g..%.3g, max residual %.1e |H|",
        len(values), seconds, backend_used, values[0], values[-1], residuals.max() / hnorm,
    )
    return Modes(values, vectors, residuals, hnorm, int(n_comp), int(nullity), backend_used, seconds)


def _rigid_null_space(H: sp.spmatrix, points):
    """`H` as CSR ``(3N, 3N)``, checked, and its rigid null space: ``(H, Z (3N, r), comp (N,), n_comp)``,
    the rigid motions `Z` of every connected component `comp` of its sparsity graph."""
    H = sp.csr_matrix(H)
    dim = H.shape[0]
    if H.shape != (dim, dim) or dim % 3:
        raise InputError(f"`H` must be square with 3N rows, shape is {H.shape}")
    n_comp, comp = csgraph.connected_components(_sparsity_graph(H), directed=False)
    if points is None:
        raise InputError("`points` are needed to remove the rigid motions")
    return H, rigid_motions(points, comp), comp, n_comp


def _solvable(n_modes: int, dim: int, available: int) -> tuple[int, bool]:
    """How many modes are computed of the `available` non-trivial ones of `dim` unknowns, and
    whether densely: ``(n_modes, dense)``, with a warning where fewer than asked."""
    if n_modes > available - 1:
        log.warning("only %d non-trivial modes exist; computing %d", available, max(available - 1, 1))
        n_modes = max(available - 1, 1)
    # ARPACK wants a Krylov space of 2 k + 1 vectors inside the non-rigid ones; asked for more,
    # it stops with "no shifts could be applied": a shape small enough is solved densely, a
    # larger one gets the modes that fit
    dense = dim <= DENSE_LIMIT or (2 * n_modes + 3 > available and dim <= DENSE_MAX)
    if not dense and 2 * n_modes + 3 > available:
        fit = max((available - 3) // 2, 1)
        log.warning("%d modes asked of %d non-trivial ones: the eigensolver computes %d", n_modes, available, fit)
        n_modes = fit
    return n_modes, dense


def _dense_modes(H: sp.csr_matrix, Z: np.ndarray, n: int):
    """The `n` lowest eigenpairs of `H` orthogonal to `Z`, by a dense eigendecomposition on the
    complement of `Z`: ``(values (n,), vectors (3N, n), "dense")``."""
    Q = sla.null_space(Z.T)
    vals, vecs = np.linalg.eigh(Q.T @ (H @ Q))
    return vals[:n], Q @ vecs[:, :n], "dense"


def _sparse_modes(H: sp.csr_matrix, Z: np.ndarray, n: int, shift: float, backend: str, rng, tol: float,
                  search_missed):
    """The `n` eigenpairs of `H` nearest `shift` orthogonal to `Z` by shift-invert Lanczos, with
    Lanczos's missed partners searched for when ``search_missed()`` (:func:`may_be_degenerate`):
    ``(values (n,) ascending, vectors (3N, n), backend)``."""
    solve, backend_used = _factorized(H, shift, backend)
    with threadpool_limits(limits=1, user_api="blas"):  # ARPACK's own BLAS too
        vals, vecs = _lanczos(H, shift, solve, Z, n, rng, tol)
        if search_missed():
            vals, vecs = _missed_partners(H, shift, solve, Z, vals, vecs, rng, tol)
    order = np.argsort(vals)
    return vals[order], vecs[:, order], backend_used


def _factorized(H: sp.csr_matrix, shift: float, backend: str):
    """:func:`factorize` of ``H - shift I`` on one BLAS thread: ``(solve, backend used)``."""
    A = (H - shift * sp.eye(H.shape[0], format="csr")).tocsc()
    backend = _imported(backend)
    with threadpool_limits(limits=1, user_api="blas"):
        return factorize(A, backend)


def _cut_whole(values: np.ndarray, vectors: np.ndarray, n_modes: int):
    """The first `n_modes` eigenpairs, fewer where the cut would split a degenerate eigenspace
    (:func:`whole_eigenspaces`), each vector's sign fixed (:func:`_normalize_signs`)."""
    keep = whole_eigenspaces(values, n_modes)
    if keep < n_modes:
        log.info("modes: %d kept of %d, so as not to cut the eigenspace that mode %d shares with mode %d",
                 keep, n_modes, n_modes, n_modes + 1)
    values, vectors = values[:keep], vectors[:, :keep]
    return values, _normalize_signs(np.ascontiguousarray(vectors))
