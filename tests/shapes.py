"""Synthetic articulated shapes with known parts, built by the tests."""

from __future__ import annotations

import numpy as np


def _smoothstep(x):
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3 - 2 * x)


def capsule_chain(
    n_segments=4, *, length=1.0, radius=0.25, bend=35.0, neck=0.4, joint_width=0.06, n_around=16, per_length=36
):
    """A closed tube along a bent planar polyline, narrowing at the joints.

    Returns ``points (N, 3), faces (F, 3), labels (N,)`` with the segment of
    every vertex (the joints at s = k * length split the segments).
    """
    total = n_segments * length
    ns = int(per_length * n_segments) + 1
    s = np.linspace(0.0, total, ns)
    joints = np.arange(1, n_segments) * length
    w = joint_width * length
    r = radius * np.ones_like(s)
    for j in joints:
        r *= 1.0 - (1.0 - neck) * np.exp(-(((s - j) / w) ** 2))
    # bend angle grows smoothly across each joint
    phi = np.zeros_like(s)
    signs = np.where(np.arange(len(joints)) % 2 == 0, 1.0, -1.0)
    for j, sg in zip(joints, signs, strict=True):
        phi += sg * np.deg2rad(bend) * _smoothstep((s - j + w) / (2 * w))
    ds = np.diff(s, prepend=s[0])
    c = np.stack([np.cumsum(np.cos(phi) * ds), np.cumsum(np.sin(phi) * ds), np.zeros_like(s)], 1)
    t = np.stack([np.cos(phi), np.sin(phi), np.zeros_like(s)], 1)
    nrm = np.stack([-np.sin(phi), np.cos(phi), np.zeros_like(s)], 1)
    b = np.array([0.0, 0.0, 1.0])
    # hemispherical caps: extra rings beyond both ends
    cap = np.linspace(0.0, np.pi / 2, 7)[1:-1]
    rings_s, rings_c, rings_r, rings_n = [], [], [], []
    for ang in cap[::-1]:
        rings_c.append(c[0] - t[0] * radius * np.sin(ang))
        rings_r.append(r[0] * np.cos(ang))
        rings_n.append(nrm[0])
        rings_s.append(-1.0)
    for i in range(ns):
        rings_c.append(c[i])
        rings_r.append(r[i])
        rings_n.append(nrm[i])
        rings_s.append(s[i])
    for ang in cap:
        rings_c.append(c[-1] + t[-1] * radius * np.sin(ang))
        rings_r.append(r[-1] * np.cos(ang))
        rings_n.append(nrm[-1])
        rings_s.append(total + 1.0)
    rings_c, rings_r, rings_n, rings_s = map(np.array, (rings_c, rings_r, rings_n, rings_s))
    nr = len(rings_c)
    a = np.linspace(0, 2 * np.pi, n_around, endpoint=False)
    pts = (
        rings_c[:, None, :]
        + rings_r[:, None, None] * (np.cos(a)[None, :, None] * rings_n[:, None, :] + np.sin(a)[None, :, None] * b)
    ).reshape(-1, 3)
    pole0 = c[0] - t[0] * radius
    pole1 = c[-1] + t[-1] * radius
    pts = np.vstack([pts, pole0, pole1])
    idx = np.arange(nr * n_around).reshape(nr, n_around)
    i0, i1 = idx[:-1], idx[1:]
    j0, j1 = i0[:, np.r_[1:n_around, 0]], i1[:, np.r_[1:n_around, 0]]
    faces = np.concatenate(
        [np.stack([i0, j0, i1], -1).reshape(-1, 3), np.stack([j0, j1, i1], -1).reshape(-1, 3)]
    )
    p0, p1 = nr * n_around, nr * n_around + 1
    first, last = idx[0], idx[-1]
    faces = np.concatenate(
        [
            faces,
            np.stack([np.full(n_around, p0), np.roll(first, -1), first], 1),
            np.stack([np.full(n_around, p1), last, np.roll(last, -1)], 1),
        ]
    )
    ring_label = np.clip(np.searchsorted(joints, rings_s, side="right"), 0, n_segments - 1)
    labels = np.concatenate([np.repeat(ring_label, n_around), [0, n_segments - 1]])
    return pts, faces.astype(np.int64), labels


def limb_star(n_limbs=5, *, body=0.35, length=1.1, radius=0.12, neck=0.5, joint_width=0.06, n_points=6000, rng=0):
    """A point cloud: a sphere with `n_limbs` capped tubes, each with a neck
    (its narrowest ring) just outside the body. Returns ``points (N, 3),
    labels (N,)``: 0 for the body and the stubs up to the necks, a limb's
    number beyond its neck."""
    rng = np.random.default_rng(rng)
    # limb directions: spread on the sphere (Fibonacci)
    k = np.arange(n_limbs) + 0.5
    z = 1 - 2 * k / n_limbs
    th = np.pi * (1 + 5**0.5) * k
    dirs = np.stack([np.sqrt(1 - z**2) * np.cos(th), np.sqrt(1 - z**2) * np.sin(th), z], 1)
    start = 0.6 * body

    def limb_radius(s):
        return radius * (1.0 - (1.0 - neck) * np.exp(-(((s - joint) / (joint_width * length)) ** 2)))

    joint = body + 2.0 * joint_width * length

    area_body = 4 * np.pi * body**2
    area_limb = 2 * np.pi * radius * (length - start)
    dens = n_points / (area_body + n_limbs * area_limb)
    # body
    nb = int(area_body * dens * 1.4)
    v = rng.standard_normal((nb, 3))
    pb = body * v / np.linalg.norm(v, axis=1, keepdims=True)
    parts, labels, prims = [pb], [np.zeros(nb, np.int64)], [np.zeros(nb, np.int64)]
    for li, d in enumerate(dirs):
        e1 = np.cross(d, [1.0, 0, 0] if abs(d[0]) < 0.9 else [0, 1.0, 0])
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(d, e1)
        m = int(area_limb * dens * 1.2)
        s = rng.uniform(start, length, m)
        a = rng.uniform(0, 2 * np.pi, m)
        rr = limb_radius(s)
        p = s[:, None] * d + rr[:, None] * (np.cos(a)[:, None] * e1 + np.sin(a)[:, None] * e2)
        # a hemispherical cap at the tip
        mc = int(2 * np.pi * radius**2 * dens)
        v = rng.standard_normal((mc, 3))
        v /= np.linalg.norm(v, axis=1, keepdims=True)
        v[v @ d < 0] -= 2 * np.outer(v[v @ d < 0] @ d, d)
        pc = length * d + radius * v
        parts.append(np.vstack([p, pc]))
        labels.append(np.where(np.concatenate([s, np.full(mc, length)]) > joint, li + 1, 0))
        prims.append(np.full(m + mc, li + 1, np.int64))
    pts = np.vstack(parts)
    lab = np.concatenate(labels)
    prim = np.concatenate(prims)
    # drop points inside another primitive
    inside_body = (np.linalg.norm(pts, axis=1) < body * 0.999) & (prim > 0)
    keep = ~inside_body
    for li, d in enumerate(dirs):
        s = pts @ d
        radial = np.linalg.norm(pts - s[:, None] * d, axis=1)
        inside = (s > start) & (s < length) & (radial < limb_radius(s) * 0.999) & (prim != li + 1)
        keep &= ~inside
    return pts[keep], lab[keep]


def rigid_motion(points, *, angle=0.7, axis=(1.0, 2.0, 0.5), shift=(3.0, -1.0, 2.0), scale=1.0):
    axis = np.asarray(axis) / np.linalg.norm(axis)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    R = np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K
    return scale * points @ R.T + np.asarray(shift)


def agreement(pred, truth):
    """Fraction of points whose label matches after the best one-to-one relabelling."""
    from scipy.optimize import linear_sum_assignment

    _, p = np.unique(pred, return_inverse=True)
    _, t = np.unique(truth, return_inverse=True)
    M = np.zeros((p.max() + 1, t.max() + 1))
    np.add.at(M, (p, t), 1)
    r, c = linear_sum_assignment(-M)
    return M[r, c].sum() / len(pred)


def revolution(x, r, *, n_around=24):
    """A closed surface of revolution about the x axis: rings of radius `r` at `x`
    (both (M,), the first and last rings closed by poles). Returns ``points, faces``."""
    a = np.linspace(0, 2 * np.pi, n_around, endpoint=False)
    rings = np.stack([np.repeat(x, n_around), np.outer(r, np.cos(a)).ravel(), np.outer(r, np.sin(a)).ravel()], 1)
    pts = np.vstack([rings, [x[0] - 0.5 * (x[1] - x[0]), 0, 0], [x[-1] + 0.5 * (x[-1] - x[-2]), 0, 0]])
    m = len(x)
    idx = np.arange(m * n_around).reshape(m, n_around)
    i0, i1 = idx[:-1], idx[1:]
    j0, j1 = i0[:, np.r_[1:n_around, 0]], i1[:, np.r_[1:n_around, 0]]
    faces = np.concatenate([np.stack([i0, j0, i1], -1).reshape(-1, 3), np.stack([j0, j1, i1], -1).reshape(-1, 3)])
    p0, p1 = m * n_around, m * n_around + 1
    faces = np.concatenate([faces, np.stack([np.full(n_around, p0), np.roll(idx[0], -1), idx[0]], 1),
                            np.stack([np.full(n_around, p1), idx[-1], np.roll(idx[-1], -1)], 1)])
    return pts, faces.astype(np.int64)


def lollipop(*, stick=2.5, root=0.3, tip=0.15, n_rings=160, n_around=24):
    """A ball of radius 1 at the origin with a stick along +x that tapers from
    radius `root` where it leaves the ball (a concave fillet, x = 1) to `tip` at
    its end (x = 1 + `stick`, a round cap). Returns ``points, faces``."""
    end = 1.0 + stick
    x = np.linspace(-1.0, end + tip, n_rings)[1:-1]
    ball = np.sqrt(np.clip(1.0 - x**2, 0.0, None))
    taper = root + (tip - root) * np.clip((x - 1.0) / stick, 0.0, 1.0)
    rod = np.where(x <= end, taper, np.sqrt(np.clip(tip**2 - (x - end) ** 2, 0.0, None)))
    rod = np.where(x < 0, 0.0, rod)
    k = 30.0  # a smooth maximum: the fillet where the stick leaves the ball
    r = np.log(np.exp(k * ball) + np.exp(k * rod) - 1.0 + 1e-12) / k
    return revolution(x, np.maximum(r, 1e-3), n_around=n_around)
