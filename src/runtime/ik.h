// Arm IK of the runtime: after the network, re-solve the shoulder and elbow local rotations of
// both arms (optionally the collars) so the FK wrists meet the tracked wrists, staying close to
// the network's pose. Three solvers: an exact analytic two-bone solve (default), the paper's Adam
// on axis-angle parameters (for the ablation) and Levenberg-Marquardt. docs/ik.md explains them.
#pragma once

#include <string>

#include "core/rotation.h"
#include "core/skeleton.h"

namespace ap {

enum class IkMethod {
  kAnalytic,           // closed-form two-bone solve, exact when reachable
  kAdam,               // the paper: Adam on axis-angle, fixed iterations
  kLevenbergMarquardt  // damped Gauss-Newton with a small pull towards the network's pose
};
// "analytic", "adam", "lm".
const char* IkMethodName(IkMethod method);
// Accepts the names above (and "levenberg-marquardt"); false for anything else.
bool ParseIkMethod(const std::string& name, IkMethod* out);

struct IkResult {
  double error_before[2] = {0, 0};  // wrist distance to its target, metres (left, right)
  double error_after[2] = {0, 0};
  int iterations = 0;  // analytic: 1; Adam: the iterations run; LM: the most either arm used
};

// One IK job over one frame (ozz-animation style: fill in, Validate, Run). Only the arm joints of
// local_rotations change: shoulders 16/17, elbows 18/19, collars 13/14 with use_collars, and the
// wrists 20/21 when a target wrist rotation is given.
struct ArmIkJob {
  const Skeleton* skeleton = nullptr;    // SMPL-22, or one with the same topology
  Mat3* local_rotations = nullptr;       // in/out, 22 entries (local[0] = pelvis global rotation)
  Vec3 root_translation = Vec3::Zero();  // as ForwardKinematics takes it
  Vec3 target_wrist[2] = {Vec3::Zero(), Vec3::Zero()};  // world positions (left, right)
  // Optional world wrist orientations: after the arm moves, the wrist's local rotation is
  // re-solved so that its global orientation equals the tracked one.
  const Mat3* target_wrist_rotation[2] = {nullptr, nullptr};
  IkMethod method = IkMethod::kAnalytic;
  // Also move the collars: analytic, only when a target is out of reach of the arm (the collar
  // swings the shoulder towards it by at most max_collar_angle); Adam / LM, as parameters.
  bool use_collars = false;
  double max_collar_angle = 0.35;  // radians (analytic)
  // Analytic: the largest shoulder-wrist distance used, as a fraction of upper arm + forearm,
  // so that an out-of-reach target leaves the elbow slightly bent instead of singular.
  double max_extension = 0.9999;
  // Adam (the paper: 5 iterations, learning rate 1e-3; the official code uses 0.1).
  int iterations = 5;
  double learning_rate = 1e-3;
  // Levenberg-Marquardt: at most lm_iterations steps per arm, stopping once the wrist is within
  // lm_tolerance metres or the cost stops falling; lm_regularization (m^2 / rad^2) pulls the
  // axis-angle parameters towards the network's (it leaves a bias of ~1e-6 m at 1e-6).
  int lm_iterations = 10;
  double lm_regularization = 1e-6;
  double lm_tolerance = 1e-6;

  // True when the job can run; otherwise false and, when why is not null, the reason.
  bool Validate(std::string* why) const;
  // Solves both arms in place. False (nothing changed) when Validate fails. result may be null.
  bool Run(IkResult* result) const;
};

// Leg IK against the floor (one frame, after the arms): a foot the network put below the floor
// is lifted onto it by re-solving that leg's hip and knee (the analytic two-bone solve), with
// the foot's global orientation kept, so it comes up flat as it was. A foot at or above the
// floor is not touched, so the job never moves a body that does not go through the floor.
// "Below": the ankle lower than min_ankle_height or the foot joint (the ball of the foot) lower
// than min_foot_height above floor_y; the lift is the larger shortfall. A leg that cannot reach
// (the pelvis itself too low) bends as far as the two-bone solve allows.
struct FloorIkJob {
  const Skeleton* skeleton = nullptr;    // SMPL-22, or one with the same topology
  Mat3* local_rotations = nullptr;       // in/out, 22 entries; only hips, knees, ankles change
  Vec3 root_translation = Vec3::Zero();  // as ForwardKinematics takes it
  double floor_y = 0.0;                  // the floor's height in the body's frame, metres
  // SMPL's ankle and ball-of-foot joints above the sole when the foot is flat on the floor:
  // kSmplFootContact for the foot joint (the retargeted takes' contact height), and the same
  // plus the rest ankle's height above the foot joint (5.6 cm) for the ankle.
  double min_ankle_height = kSmplFootContact + 0.056;
  double min_foot_height = kSmplFootContact;
  bool Validate(std::string* why) const;
  // Lifts the feet in place; false (nothing changed) when Validate fails. lifted, when not
  // null, receives each leg's lift in metres (0 where the foot was not below the floor).
  bool Run(double lifted[2] = nullptr) const;
};

// Pelvis and spine IK for a body with a tracked pelvis (the four-input model; before the arm
// IK): the pelvis takes the target pelvis pose; spine1-3 first turn the chest back to the
// orientation the pose gave it, then swing (a third of the turn each, then spine1 makes up the
// rest) so that the head joint lies on the line from spine1 to the target head. The head, both
// thighs and both upper arms keep the global orientations the pose gave them: a network places
// the limbs well in the world (it sees the hands and the head) and the trunk less well, so only
// the trunk is moved onto the trackers. The pelvis-to-head distance stays the pose's own; where
// the targets are farther apart or closer, the whole body moves along that line by the
// difference, so the head is always on its target (the user's view) and the pelvis is off its
// target by that difference alone. docs/ik.md "A pelvis tracker" has the measurements.
struct SpineIkJob {
  const Skeleton* skeleton = nullptr;  // SMPL-22, or one with the same topology
  // In/out, 22 entries (local[0] = pelvis global rotation): only the pelvis, hips, spine1-3, head
  // and shoulders change.
  Mat3* local_rotations = nullptr;
  Vec3* root_translation = nullptr;   // out, as ForwardKinematics takes it
  Vec3 target_pelvis = Vec3::Zero();  // world position of the pelvis joint
  Mat3 target_pelvis_rotation = Mat3::Identity();
  Vec3 target_head = Vec3::Zero();  // world position of the head joint
  bool Validate(std::string* why) const;
  // Solves in place; false (nothing changed) when Validate fails. pelvis_error, when not null,
  // receives the pelvis's distance from its target afterwards, metres.
  bool Run(double* pelvis_error = nullptr) const;
};

// Foot planting (after FloorIkJob, one frame of a stream): a foot the pose puts on the floor and
// nearly still is held where it landed, by the same two-bone leg solve, until the pose lifts it
// or carries it away; it is then eased back onto the pose's foot. This removes the sliding of
// feet that should stand ("foot skating"). The anchors live in a FootPlantState, one per stream,
// carried from frame to frame (a new stream: a fresh state).
struct FootPlantState {
  struct Foot {
    bool planted = false;
    Vec3 anchor = Vec3::Zero();          // the ankle's world position while planted
    Vec3 release_offset = Vec3::Zero();  // at the release: the held ankle minus the pose's
    double release_left_s = 0;           // easing time left after a release
    bool have_last = false;
    Vec3 last_ankle = Vec3::Zero();  // the pose's ankle in the frame before (for its speed)
  };
  Foot foot[2];  // left, right
};

struct FootPlantJob {
  // The skeleton, the pose (in/out: only hips, knees and ankles change), its root translation
  // and the floor, as for the floor IK (whose minimum heights this job does not use).
  FloorIkJob legs;
  double dt = 1.0 / 60;             // seconds since the stream's previous frame
  FootPlantState* state = nullptr;  // in/out
  // Contact: the foot joint within contact_height of its flat-on-the-floor height
  // (kSmplFootContact above floor_y) while the pose's ankle moves horizontally slower than
  // contact_speed. Release: the foot joint above release_height, the pose's ankle farther than
  // release_distance (horizontally) from the anchor, or the anchor out of the leg's reach.
  // The defaults trade foot skating against position error (docs/ik.md "Feet").
  double contact_height = 0.03, contact_speed = 0.3;
  double release_height = 0.06, release_distance = 0.1;
  double ease_s = 0.15;  // seconds to ease a released foot back onto the pose's
  // While a foot is held, its anchor eases toward the pose's ankle with this time constant
  // (seconds; 0: held where it landed), so a held foot creeps after the pose instead of
  // keeping the error the pose had when it landed.
  double anchor_follow_s = 0;
  // When not null: the model's probabilities that the left and right feet stand (a network
  // with foot contacts). They replace the speed test: a foot within release_height of the floor
  // is planted once its probability reaches stand_probability_on, and released when it falls
  // below stand_probability_off (or by the height, distance and reach tests above).
  const double* stand_probability = nullptr;
  double stand_probability_on = 0.5, stand_probability_off = 0.3;
  bool Validate(std::string* why) const;
  // Plants or eases the feet in place; false (nothing changed) when Validate fails.
  bool Run() const;
};

// SMPL-22 arm joints; side 0 = left, 1 = right.
struct ArmJoints {
  int collar, shoulder, elbow, wrist;
};
ArmJoints SmplArm(int side);

// The numerical solvers' model of one arm: the wrist position as a function of the axis-angle
// vectors of the chain joints ([collar,] shoulder, elbow), everything else fixed. Exposed so the
// tests can check the analytic Jacobian against finite differences.
struct ArmModel {
  int num_joints = 2;  // 2 (shoulder, elbow) or 3 (collar, shoulder, elbow)
  int joints[3] = {0, 0, 0};
  Mat3 base_rotation = Mat3::Identity();  // global rotation of the first chain joint's parent
  Vec3 base_position = Vec3::Zero();      // world position of the first chain joint
  Vec3 offsets[3];  // rest offsets of the chain joints after the first, then of the wrist

  // Model of arm `side` of the pose (skeleton validated by the caller).
  static ArmModel Make(const Skeleton& skeleton, const Mat3* local_rotations,
                       const Vec3& root_translation, int side, bool with_collar);
  // Wrist position for theta (3 * num_joints values). jacobian, when not null, receives the
  // 3 x (3 * num_joints) derivative d wrist / d theta, column-major (column k at 3 * k).
  // last_rotation, when not null, receives the elbow's global rotation.
  Vec3 Wrist(const double* theta, double* jacobian, Mat3* last_rotation = nullptr) const;
};

}  // namespace ap
