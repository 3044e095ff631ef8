"""Eigensolver strategies for the lowest modes of the ARAP Hessian.

    python benchmarks/modes_solvers.py [MESH] [--modes 100]

Compares, on one mesh (default: the 48k horse, subsampled to ~19.5k points):
  - ARAP shift-invert Lanczos (ARPACK) with one CHOLMOD/SuperLU solve per step,
    BLAS limited to one thread and with two threads;
  - a block Krylov basis built with multi-right-hand-side solves, then
    Rayleigh-Ritz with H (block width x steps);
and prints seconds, solves and the largest residual relative to |H|.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.sparse import csgraph
from threadpoolctl import threadpool_limits

import modalparts as mp
from modalparts.analysis.modes import _spectral_norm, factorize, rigid_motions

DEFAULT = Path(__file__).resolve().parents[2] / "shared" / "data" / "meshes" / "horse-48k.ply"


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("mesh", nargs="?", type=Path, default=DEFAULT)
    ap.add_argument("--modes", type=int, default=100)
    args = ap.parse_args()
    prep = mp.prepare(mp.load(args.mesh))
    W = mp.neighborhood(prep.points, prep.faces)
    H = mp.arap_hessian(prep.points, W)
    _, comp = csgraph.connected_components(W, directed=False)
    Z = rigid_motions(prep.points, comp)
    rng = np.random.default_rng(0)
    hn = _spectral_norm(H, rng)
    k = args.modes
    shift = -1e-7 * hn
    A = (H - shift * sp.eye(H.shape[0])).tocsc()
    t = time.perf_counter()
    solve, backend = factorize(A)
    print(f"{len(prep.points)} points, {H.shape[0]} unknowns, {backend} factorization {time.perf_counter() - t:.2f} s")

    def P(X):
        return X - Z @ (Z.T @ X)

    for threads in (1, 2):
        count = [0]

        def op(x, count=count):
            count[0] += 1
            return P(solve(P(x)))

        L = spla.LinearOperator(H.shape, matvec=op, dtype=float)
        t = time.perf_counter()
        with threadpool_limits(threads):
            vals, vecs = spla.eigsh(H, k=k, sigma=shift, which="LM", OPinv=L, v0=P(rng.standard_normal(H.shape[0])),
                                    ncv=2 * k + 1, tol=1e-6)
        res = np.linalg.norm(H @ vecs - vecs * vals, axis=0).max() / hn
        print(f"ARPACK, {threads} BLAS thread(s): {time.perf_counter() - t:.1f} s, {count[0]} solves, "
              f"residual {res:.1e} |H|")

    for width, steps in ((60, 5), (40, 9)):
        t = time.perf_counter()
        X = np.linalg.qr(P(rng.standard_normal((H.shape[0], width))))[0]
        blocks = [X]
        for _ in range(steps):
            Y = P(solve(np.asfortranarray(P(blocks[-1]))))
            Q = np.hstack(blocks)
            for _ in range(2):
                Y = Y - Q @ (Q.T @ Y)
            blocks.append(np.linalg.qr(Y)[0])
        Q = np.hstack(blocks)
        HQ = H @ Q
        th, S = np.linalg.eigh(0.5 * ((Q.T @ HQ) + (Q.T @ HQ).T))
        X, HX = Q @ S[:, :k], HQ @ S[:, :k]
        res = np.linalg.norm(HX - X * th[:k], axis=0).max() / hn
        print(f"block Krylov {width} x {steps + 1}: {time.perf_counter() - t:.1f} s, {width * steps} solves, "
              f"residual {res:.1e} |H|")


if __name__ == "__main__":
    main()
