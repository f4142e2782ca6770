# Imports a .glb / .gltf that avatarposer wrote (io/gltf.h) into an empty Blender scene and
# prints what Blender made of it: each armature with its bone count and its action's frame range,
# each mesh with the armature deforming it and where it is at the first and last key, and the
# scene's frame rate and range. Blender's importer puts a key at time t on frame t x the scene's
# frame rate and leaves the frame range alone, so first the scene's rate is set to the file's
# (scenes[0].extras.fps) and after the import its range to the keys'; --as-is skips both (to see
# Blender's defaults). Exit status 1 when the first skin has no armature or, unless --as-is, its
# action does not span frames 0..frames-1 (extras.frames). Not part of `make test` (Blender is big):
#   blender -b --factory-startup --python scripts/blender-check-gltf.py -- take.glb [--as-is]
import json
import struct
import sys

import bpy
from mathutils import Vector

args = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []
as_is = "--as-is" in args
files = [a for a in args if a != "--as-is"]
if len(files) != 1:
    sys.exit("usage: blender -b --python blender-check-gltf.py -- FILE.{glb,gltf} [--as-is]")
path = files[0]

with open(path, "rb") as f:
    data = f.read()
if data[:4] == b"glTF":  # GLB: the JSON chunk follows the 12-byte header and its 8-byte head
    (length,) = struct.unpack_from("<I", data, 12)
    doc = json.loads(data[20:20 + length])
else:
    doc = json.loads(data)
extras = doc["scenes"][doc.get("scene", 0)].get("extras", {})
fps, frames = extras.get("fps"), extras.get("frames")

bpy.ops.wm.read_factory_settings(use_empty=True)
scene = bpy.context.scene
if not as_is and fps:
    scene.render.fps = round(fps)  # the importer uses render.fps alone, not fps / fps_base
    scene.render.fps_base = 1.0
# FLAT: our normals are flat anyway, and the default ("NORMALS") fails in Debian 12's Blender 3.4.1
# (np.bool, which numpy 1.24 removed).
bpy.ops.import_scene.gltf(filepath=path, import_shading="FLAT")

armatures = [o for o in scene.objects if o.type == "ARMATURE"]
ranges = [o.animation_data.action.frame_range for o in armatures
          if o.animation_data and o.animation_data.action]
if not as_is and ranges:
    scene.frame_start = int(min(r[0] for r in ranges))
    scene.frame_end = int(round(max(r[1] for r in ranges)))

print(f"{path}: file extras fps {fps} frames {frames}")
print(f"armatures: {len(armatures)}")
for o in armatures:
    action = o.animation_data.action if o.animation_data else None
    span = f"{action.frame_range[0]:g}..{action.frame_range[1]:g}" if action else "none"
    print(f"  {o.name}: {len(o.data.bones)} bones, action {action.name if action else None}"
          f" frames {span}")
meshes = [o for o in scene.objects if o.type == "MESH"]
for o in meshes:
    arma = [m.object.name for m in o.modifiers if m.type == "ARMATURE" and m.object]
    where = []
    for frame in (scene.frame_start, scene.frame_end):
        scene.frame_set(frame)
        mesh = o.evaluated_get(bpy.context.evaluated_depsgraph_get()).to_mesh()
        centre = sum((o.matrix_world @ v.co for v in mesh.vertices), Vector()) / len(mesh.vertices)
        where.append(f"frame {frame} ({centre.x:.3f}, {centre.y:.3f}, {centre.z:.3f})")
    print(f"  mesh {o.name}: {len(o.data.vertices)} vertices, {len(o.vertex_groups)} vertex groups,"
          f" deformed by {arma}; centre {', '.join(where)}")
print(f"scene: {scene.render.fps / scene.render.fps_base:g} fps, frames {scene.frame_start}.."
      f"{scene.frame_end}")

first = doc["skins"][0].get("name") if doc.get("skins") else None
match = [o for o in armatures if o.name == first]
if not match:
    sys.exit(f"FAILED: no armature '{first}'")
if not as_is and frames:
    action = match[0].animation_data.action if match[0].animation_data else None
    span = tuple(round(x, 3) for x in action.frame_range) if action else None
    if span != (0, frames - 1) and not (frames == 1 and span and span[0] == 0):
        sys.exit(f"FAILED: '{first}' keys span frames {span}, want 0..{frames - 1}")
print("ok")
