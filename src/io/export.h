// Motion export helpers shared by the glTF, NPZ and viewer-page writers and the convert / view
// commands: an SMPL-22 motion as AMASS-style SMPL parameters (.npz: poses, trans, betas, gender,
// mocap_framerate, Z-up, the inverse of LoadAmass), reading a motion by file extension, a motion
// sanity check, the frame rate the writers store (WholeFrameRate) and base64.
#pragma once

#include <string>

#include "core/motion.h"
#include "io/npy.h"

namespace ap {

// True when the skeleton has SMPL-22's 22 joints and parents (names and offsets may differ).
bool IsSmpl22Skeleton(const Skeleton& skeleton);

// Throws ap::Error ("what: ...") unless the motion is well formed: a valid skeleton, fps > 0,
// at least one frame, num_frames * J rotations and translations, every value finite.
void CheckMotion(const Motion& motion, const std::string& what);

// A rate within 1e-4 (relative) of a whole number is that number, any other stays as it is: a
// BVH's Frame Time of 0.0083333 s is 120.00048 fps, which AMASS scripts that compare with 60 or
// 120 would refuse and which no Blender scene (whole frames per second) can play.
double WholeFrameRate(double fps);

struct AmassExportOptions {
  // Columns of `poses`: 66 (root + 21 body joints), 72 (SMPL, 2 hand joints) or 156 (SMPL+H,
  // 30 hand joints); the columns past the body are zeros.
  int pose_columns = 66;
  std::string gender = "neutral";
  int num_betas = 16;  // betas are zeros: the shape is the motion's skeleton
};

// AMASS parameters of an SMPL-22 motion: poses[f] = (C^T R_root, local rotations of joints
// 1..21) as axis-angle, trans[f] = C^T root_translation - J0 with C = AmassZUpToYUp() and J0 =
// the skeleton's pelvis rest position (offsets[0]), so LoadAmass(file, {skeleton}) gives the
// motion back. Non-root translations are not representable and are ignored (they are the
// skeleton offsets in SMPL motions). Throws ap::Error for non-SMPL-22 or malformed motions.
NpzArchive MotionToAmass(const Motion& smpl_motion, const AmassExportOptions& options = {});
// MotionToAmass written with WriteNpz (atomic).
void WriteAmassNpz(const std::string& path, const Motion& smpl_motion,
                   const AmassExportOptions& options = {});

// A motion whose joints carry SMPL-22's 22 names with SMPL-22's parent relations, in any order
// (a BVH lists joints depth first: pelvis, left_hip, left_knee, ...), put into SMPL-22's joint
// order. Returns false (and leaves *out alone) for any other skeleton.
bool ReorderToSmpl22(const Motion& motion, Motion* out);

// Reads a .bvh (ReadBvhMotion; fps_override > 0 replaces the header's rate; SMPL-22 joints are
// put in SMPL-22 order with ReorderToSmpl22) or an AMASS .npz
// (LoadAmass on Smpl22(), every frame; fps_override > 0 keeps every round(source / override)-th
// frame) by the file's extension. Throws ap::Error for other extensions and bad files.
// bvh_scale multiplies BVH offsets and positions (0.01: centimetres to metres); 0 guesses the
// file's unit (GuessBvhUnit).
Motion ReadMotionFile(const std::string& path, double fps_override = 0.0, double bvh_scale = 1.0);

// Standard base64 (RFC 4648, '+' '/', '=' padding) of bytes: .gltf data: URIs, viewer pages.
std::string Base64(const std::string& bytes);

// Lower-case extension of a path with its dot (".bvh"), or "" when there is none.
std::string FileExtension(const std::string& path);

}  // namespace ap
