"""Local thickness by shrinking medial balls (modalparts.segmentation.thickness)."""

import numpy as np
import trimesh

from modalparts.segmentation.thickness import local_thickness, medial_radius
from modalparts.shape import mesh_edges, vertex_normals

from shapes import capsule_chain, lollipop


def test_a_sphere_has_its_radius_everywhere():
    m = trimesh.creation.icosphere(subdivisions=4, radius=2.0)
    p, f = np.asarray(m.vertices), np.asarray(m.faces)
    r = medial_radius(p, vertex_normals(p, f))
    assert np.allclose(r, 2.0, rtol=0.02)


def test_a_tube_has_its_radius_and_the_radius_scales_with_the_shape():
    p, f, _ = capsule_chain(1, bend=0.0, radius=0.25, per_length=60, n_around=24)
    n = vertex_normals(p, f)
    r = medial_radius(p, n)
    mid = np.abs(p[:, 0] - 0.5) < 0.25  # away from the caps
    assert np.allclose(r[mid], 0.25, rtol=0.05)
    assert np.allclose(medial_radius(7.0 * p, n)[mid], 7.0 * r[mid], rtol=1e-6)


def test_thickness_follows_a_taper_and_is_smooth():
    p, f = lollipop()
    t = local_thickness(p, vertex_normals(p, f), mesh_edges(f))
    x = p[:, 0]
    assert np.median(t[np.abs(x) < 0.5]) > 0.8  # the ball
    near, far = (x > 1.4) & (x < 1.6), (x > 3.0) & (x < 3.2)
    assert np.median(t[near]) > np.median(t[far]) > 0.1  # the stick tapers towards its tip
