// glTF 2.0 export of motions as skinned armatures that Blender and three.js import as bones:
// binary .glb, or JSON .gltf with the buffer inlined as a base64 data: URI (one file either way).
// Per skeleton: an armature node ("skeleton") over one node per joint (named after it, rest
// translation = the skeleton offset, no rotation); a skin ("skeleton": those joints, inverse bind
// matrices of the rest pose, skeleton = the root joint); a mesh node ("body", at the scene root,
// never under a joint) with a tapered square prism along each bone, parent joint to child joint,
// every vertex weighted 1 to the parent joint (POSITION, NORMAL, JOINTS_0 unsigned short,
// WEIGHTS_0 float). One animation: a LINEAR rotation channel per joint, a translation channel for
// the root and for any joint whose translation is animated, key k at k / fps. A second motion
// (the ground truth) can ride along in the same scene and animation with its own armature, skin
// and body, every name prefixed ("gt_pelvis", "gt_skeleton", "gt_body").
//
// Frame rate: glTF has none (key times are seconds), so the first motion's rate (WholeFrameRate,
// io/export.h; the key times use it too) and frame count go in the document's and the scene's
// `extras`, {"fps": 60.0, "frames": N}; three.js shows them as gltf.userData and
// gltf.scene.userData. Blender 3.4's importer has no frame-rate option: it puts a key at time t
// on frame t x the scene's render.fps (24 by default; fps_base is ignored), from frame 0, leaves
// the scene's frame range (1..250) as it was, and makes the scene's extras custom properties of
// the Blender scene. So set the scene's frame rate to the file's before importing: keys then land
// on frames 0..N-1 (scripts/blender-check-gltf.py does so and sets the frame range).
// Reading: CheckGltf / ReadGltfFile check a file's stated sizes before the viewer page takes it.
#pragma once

#include <string>

#include "core/motion.h"

namespace ap {

struct GltfOptions {
  // Optional second skeleton in the same scene and animation (e.g. the ground truth).
  const Motion* second = nullptr;
  std::string second_prefix = "gt_";
  // Added to every root translation of the second motion (e.g. (1, 0, 0) to stand it beside).
  Vec3 second_offset = Vec3::Zero();
  std::string animation_name = "motion";
  std::string scene_name = "avatarposer";
};

// The bytes of the .glb file. Throws ap::Error for malformed motions (see CheckMotion in
// io/export.h), skeletons of more than 65536 joints, names that are not UTF-8 and joint names
// that clash between the two skeletons.
std::string FormatGlb(const Motion& motion, const GltfOptions& options = {});
// The same document as .gltf text (JSON), the buffer as a data: URI.
std::string FormatGltf(const Motion& motion, const GltfOptions& options = {});
// FormatGlb (path ending in .glb) or FormatGltf (.gltf; other extensions are an ap::Error),
// written atomically (temporary file, then rename): on failure (ap::Error naming the path) an
// existing file is left as it was.
void WriteGltf(const std::string& path, const Motion& motion, const GltfOptions& options = {});

// Reading (`avatarposer view`, whose page hands the file to three.js's GLTFLoader): checks that
// what a .glb or .gltf states fits what it holds, so that a small file cannot make the loader
// allocate gigabytes. A .glb's header length is the file's, its chunks lie inside it, JSON
// first; every buffer's byteLength fits the BIN chunk or its base64 data: URI (other URIs: the
// page holds one file); every bufferView lies inside its buffer and every accessor inside its
// bufferView; the accessors together (those without a bufferView are allocated as zeros) need
// at most kMaxInputBytes (core/input_limits.h). Throws ap::Error naming `where`.
void CheckGltf(const std::string& bytes, const std::string& where);
// The bytes of a .glb or .gltf file of at most kMaxInputBytes (checked before it is read),
// after CheckGltf.
std::string ReadGltfFile(const std::string& path);

}  // namespace ap
