"""The rig of the parts (Sec. 7): association weights, the skeleton, and the skinning that
poses and fits it. Named ``rigging`` because :func:`modalparts.rig` is the function that makes one."""
