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
