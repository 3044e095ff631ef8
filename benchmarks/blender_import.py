"""Import a rig.glb with Blender's own glTF importer and report what came in.

Not part of the test suite (Blender is not installed by CI). Run it with
Debian's Blender (``apt-get install blender python3-numpy``; 3.4 on Debian 12)::

    blender -b --factory-startup --python benchmarks/blender_import.py -- OUT/rig.glb [JOINT:AXIS:DEGREES ...]

It prints one JSON line: the armature's bone count and names, the mesh's
vertex count, its vertex groups (one per joint that weights a vertex), whether
an Armature modifier binds them, and the largest deviation of the weights
Blender read from a sum of 1. With rotations (joint index, axis x|y|z or
a,b,c in the rest frame, degrees) it also poses those bones and writes the
evaluated (skinned) vertices next to the glb as ``blender_posed.json``, in
Blender's Z-up frame converted back to glTF's Y-up, for comparison with
:func:`modalparts.rigging.skinning.pose_vertices`.
"""

import json
import math
import sys
from pathlib import Path

import bpy  # provided by Blender
from mathutils import Matrix, Quaternion, Vector

argv = sys.argv[sys.argv.index("--") + 1 :] if "--" in sys.argv else []
if not argv:
    raise SystemExit("usage: blender -b --python blender_import.py -- FILE.glb [JOINT:AXIS:DEGREES ...]")
path = Path(argv[0])
bpy.ops.wm.read_factory_settings(use_empty=True)
try:  # Debian 12's Blender 3.4 importer still uses np.bool, which its numpy 1.24 removed
    import numpy

    if not hasattr(numpy, "bool"):
        numpy.bool = bool
except ImportError:  # the importer needs numpy: apt-get install python3-numpy
    pass
bpy.ops.import_scene.gltf(filepath=str(path))
arm = next(o for o in bpy.context.scene.objects if o.type == "ARMATURE")
mesh = next(o for o in bpy.context.scene.objects if o.type == "MESH")
me = mesh.data
n = len(me.vertices)
sums = [sum(ge.weight for ge in v.groups) for v in me.vertices]
report = {
    "bones": len(arm.data.bones),
    "bone_names": [b.name for b in arm.data.bones],
    "vertices": n,
    "vertex_groups": len(mesh.vertex_groups),
    "armature_modifier": any(m.type == "ARMATURE" and m.object == arm for m in mesh.modifiers),
    "max_weight_sum_error": max((abs(x - 1) for x in sums), default=0.0),
}
if len(argv) > 1:
    # glTF Y-up -> Blender Z-up: (x, y, z) -> (x, -z, y)
    to_blender = Matrix(((1, 0, 0), (0, 0, -1), (0, 1, 0)))
    order = json.loads(path.read_bytes()[20 : 20 + int.from_bytes(path.read_bytes()[12:16], "little")])
    joint_names = [order["nodes"][k]["name"] for k in order["skins"][0]["joints"]]
    for rot in argv[1:]:
        j, axis, deg = rot.split(":")
        ax = {"x": (1, 0, 0), "y": (0, 1, 0), "z": (0, 0, 1)}.get(axis) or tuple(float(a) for a in axis.split(","))
        pb = arm.pose.bones[joint_names[int(j)]]
        # the rotation about the joint's head, given in the armature's rest frame, into the bone's own frame
        world_axis = to_blender @ Vector(ax).normalized()
        rest = arm.data.bones[pb.name].matrix_local.to_3x3()
        local_axis = rest.inverted() @ world_axis
        pb.rotation_mode = "QUATERNION"
        pb.rotation_quaternion = Quaternion(local_axis, math.radians(float(deg))) @ pb.rotation_quaternion
    bpy.context.view_layer.update()
    ev = mesh.evaluated_get(bpy.context.evaluated_depsgraph_get()).to_mesh()
    back = to_blender.transposed()  # to glTF's frame (to_blender is orthogonal)
    P = [list(back @ (mesh.matrix_world @ v.co)) for v in ev.vertices]
    out = path.with_name("blender_posed.json")
    out.write_text(json.dumps(P))
    report["posed_written"] = str(out)
print("MODALPARTS_BLENDER " + json.dumps(report))
