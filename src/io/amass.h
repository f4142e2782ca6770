// AMASS sequences (.npz: poses, trans, betas, gender, mocap_framerate) as Motions on the SMPL-22
// skeleton, converted from AMASS's Z-up world to the project's Y-up world.
//
// World conversion: C = rotation about X by -90 degrees (x' = x, y' = z, z' = -y). SMPL places
// joint j at x_j = G_j-chain(J - J0) + J0 + trans in the Z-up world, so on our Motion (root
// translation = pelvis world position, other joints at the skeleton's offsets) the root rotation
// is C * R_root and the root translation is C * (trans + J0), J0 = the skeleton's pelvis rest
// position. Only poses[:, :66] (root + 21 body joints) are used; hand joints are ignored.
#pragma once

#include <string>
#include <vector>

#include "core/motion.h"
#include "core/skeleton.h"

namespace ap {

struct AmassOptions {
  // The SMPL-22 skeleton to put the motion on (e.g. LoadSmplSkeleton(model, betas)); empty
  // means Smpl22(). It must have SMPL-22's 22 joints and parents.
  Skeleton skeleton;
  // Keep frames 0, frame_step, 2 frame_step, ...; fps becomes source_fps / frame_step.
  // AvatarPoser keeps every second frame of 120 Hz files (frame_step = 2).
  int frame_step = 1;
  // When > 0, overrides frame_step with max(1, round(source_fps / target_fps)): frames are
  // dropped, never interpolated, so the resulting fps is source_fps / step (250 Hz with target
  // 60 gives step 4, 62.5 Hz).
  double target_fps = 0.0;
};

struct AmassSequence {
  Motion motion;
  std::vector<double> betas;  // as stored (often 16); empty if the file has none
  std::string gender;         // "male", "female", "neutral"; empty if the file has none
  double source_fps = 0.0;    // mocap_framerate of the file
};

// Throws ap::Error for files that are not AMASS motions (shape.npz, no 'poses'), malformed
// arrays (wrong shapes, non-finite values) and unreadable files; messages name file and member.
AmassSequence LoadAmass(const std::string& path, const AmassOptions& options = {});

// True for an .npz that holds a 'poses' member and is not named shape.npz; false for anything
// else, unreadable files included (for folder walkers; reads only the zip directory).
bool IsAmassMotionFile(const std::string& path);

// The Z-up (AMASS) to Y-up (project) world rotation C.
Mat3 AmassZUpToYUp();

}  // namespace ap
