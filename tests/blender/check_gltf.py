# Imports a glTF file in Blender (headless) and writes the evaluated vertex positions of its mesh at
# one frame, back in glTF axes (+Y up), as float32 x y z per vertex; prints one line
# "REPORT {json}" with Blender's version, the shape-key count and the vertex count.
#
#   blender --background --factory-startup --python check_gltf.py -- FILE.glb OUT.bin FPS FRAME
#
# The scene runs at FPS so that animation key k (time k / FPS) falls on frame k. The file is
# imported as a user imports it: Blender 3.4 clamps shape-key values to a slider range it widens
# only from the first key's weight, so the export's weights must lie within [0, 1] to play.
import json
import sys

import bpy
import numpy as np

# Debian 12's Blender 3.4 glTF importer uses np.bool, which numpy 1.24 (Debian 12's) removed: the
# import fails with an AttributeError. The alias is the builtin, so it is put back.
for name, builtin in (("bool", bool), ("int", int), ("float", float), ("object", object)):
    if name not in np.__dict__:
        setattr(np, name, builtin)

argv = sys.argv[sys.argv.index("--") + 1:]
path, out, fps, frame = argv[0], argv[1], int(argv[2]), int(argv[3])
scene = bpy.context.scene
scene.render.fps = fps
scene.render.fps_base = 1.0
for o in list(bpy.data.objects):
    bpy.data.objects.remove(o, do_unlink=True)
bpy.ops.import_scene.gltf(filepath=path)
meshes = [o for o in bpy.data.objects if o.type == "MESH"]
if len(meshes) != 1:
    raise SystemExit(f"expected one mesh object, found {len(meshes)}")
obj = meshes[0]
keys = obj.data.shape_keys.key_blocks if obj.data.shape_keys else []
scene.frame_set(frame)
depsgraph = bpy.context.evaluated_depsgraph_get()
evaluated = obj.evaluated_get(depsgraph)
mesh = evaluated.to_mesh()
co = np.empty(3 * len(mesh.vertices), dtype=np.float64)
mesh.vertices.foreach_get("co", co)
co = co.reshape(-1, 3)
world = np.array(obj.matrix_world)
co = co @ world[:3, :3].T + world[:3, 3]
# Blender is +Z up: glTF (x, y, z) = Blender (x, z, -y).
gltf = np.stack([co[:, 0], co[:, 2], -co[:, 1]], axis=1).astype(np.float32)
gltf.tofile(out)
print("\nREPORT " + json.dumps({"version": bpy.app.version_string, "shape_keys": max(0, len(keys) - 1),
                                 "vertices": len(mesh.vertices), "frame": frame}))
evaluated.to_mesh_clear()
