/* avatarposer: full-body pose from a VR headset and two hand controllers (AvatarPoser, ECCV
 * 2022), as a small C API for engines. Create an engine from a weights file, push the trackers'
 * poses each frame (any rate: they are resampled to the model's 60 Hz), read back the body's
 * 22 SMPL joints. No exceptions cross this API; every call that can fail returns a status and
 * leaves a message in ap_engine_last_error (or in the create call's error buffer).
 *
 * Coordinates: metres, right-handed, +Y up (OpenXR's stage space). Quaternions are (w, x, y, z).
 * Trackers, in order: head, left wrist, right wrist (then pelvis for a four-input model): the
 * poses of those joints, not of the devices (see the calibration options of the tools). */
#ifndef AVATARPOSER_H_
#define AVATARPOSER_H_

#include <stddef.h>

#ifdef __cplusplus
extern "C" {
#endif

#define AP_API_VERSION 3 /* 2: ap_options.smoothing; 3: ap_options.precision, ap_multi */
#define AP_NUM_JOINTS 22

typedef struct ap_engine ap_engine;

typedef struct ap_tracker {
  float position[3];
  float rotation[4]; /* w, x, y, z; normalised by the engine */
  int valid;         /* 0 when the device lost tracking: its last pose is held */
} ap_tracker;

typedef enum ap_ik { AP_IK_OFF = 0, AP_IK_ANALYTIC = 1, AP_IK_ADAM = 2, AP_IK_LM = 3 } ap_ik;

/* The network's matrix products (docs/runtime.md, "Precisions"). AUTO: the precision the weights
 * file says it was validated at (metadata "precision"), else F32. BF16 and INT8 are fast where
 * the CPU has AVX512-BF16 / AVX512-VNNI, and run (slowly) everywhere. */
typedef enum ap_precision {
  AP_PRECISION_AUTO = 0,
  AP_PRECISION_F32 = 1,
  AP_PRECISION_BF16 = 2,
  AP_PRECISION_INT8 = 3
} ap_precision;

typedef struct ap_options {
  double model_fps;      /* 60, in [1, 1000] */
  ap_ik ik;              /* AP_IK_ANALYTIC */
  int ik_wrist_rotation; /* 0; 1: the hands take the tracked wrist orientations */
  double ease_s;         /* 0.25: a tracker that comes back is blended in over this time */
  double reset_gap_s;    /* 2.0, in (0, 60]: no input for longer, or a clock jumping back by more,
                            restarts the stream */
  int smoothing;         /* 1: the weights file's own output filter (less jitter); 0: none */
  int floor;             /* 0; 1: feet kept at or above the floor at y = floor_y (leg IK);
                            2: that, and feet held where they stand (no sliding) */
  double floor_y;        /* 0: the floor's height in the input frame (0 in an OpenXR STAGE) */
  int precision;         /* an ap_precision: AP_PRECISION_AUTO */
} ap_options;

typedef struct ap_pose {
  double time;
  float local_rotation[AP_NUM_JOINTS][4];  /* w, x, y, z; [0] is the pelvis' global orientation */
  float global_rotation[AP_NUM_JOINTS][4]; /* w, x, y, z */
  float position[AP_NUM_JOINTS][3];        /* joint world positions */
  float root_translation[3];               /* SMPL "trans": pelvis = trans + rest pelvis */
  int tracking;                            /* 0 while a tracker is held or easing back */
} ap_pose;

/* Fills the defaults above. */
void ap_options_default(ap_options* options);

/* Loads a weights file; NULL on failure, with the reason in error[0..error_size). options may
 * be NULL for the defaults. */
ap_engine* ap_engine_create(const char* weights_path, const ap_options* options, char* error,
                            size_t error_size);
void ap_engine_destroy(ap_engine* engine);

/* Number of trackers the model takes (3 or 4). */
int ap_engine_num_trackers(const ap_engine* engine);

/* Pushes one frame of num_trackers trackers at time_s (seconds, increasing). Returns the number
 * of model frames it produced (0 when it is not yet time for one, or the timestamp did not
 * increase), or -1 on a usage error (see ap_engine_last_error). */
int ap_engine_push(ap_engine* engine, double time_s, const ap_tracker* trackers, int num_trackers);

/* The latest body. Returns 0, or -1 when no frame has been produced yet. */
int ap_engine_get_pose(const ap_engine* engine, ap_pose* pose);

/* Starts a new stream (the next frames use growing windows). */
void ap_engine_reset(ap_engine* engine);

/* The message of the last failed call on this engine ("" when none). */
const char* ap_engine_last_error(const ap_engine* engine);

/* Many users on one model (a server animating a crowd): each user has an engine of its own
 * (resampling, lost tracking, filter, IK), and the network steps of all users with a frame due
 * run together, one matrix product per layer. Each user's bodies are those an ap_engine of its
 * own would give. Users are 0..max_users-1: a user joins by pushing, and leaves (or starts
 * over) with ap_multi_reset_user. One thread at a time per ap_multi. */
typedef struct ap_multi ap_multi;

ap_multi* ap_multi_create(const char* weights_path, const ap_options* options, int max_users,
                          char* error, size_t error_size);
void ap_multi_destroy(ap_multi* multi);
int ap_multi_num_trackers(const ap_multi* multi);

/* Pushes one frame for each of count distinct users: users[i] at times_s[i], its trackers at
 * trackers[i * num_trackers ...]. Returns the model frames produced in all (each user's latest
 * body via ap_multi_get_pose), or -1 on a usage error, pushing nothing. */
int ap_multi_push(ap_multi* multi, int count, const int* users, const double* times_s,
                  const ap_tracker* trackers, int num_trackers);
/* User's latest body: 0, or -1 when it has none yet or user is out of range. */
int ap_multi_get_pose(const ap_multi* multi, int user, ap_pose* pose);
void ap_multi_reset_user(ap_multi* multi, int user);
const char* ap_multi_last_error(const ap_multi* multi);

/* SMPL-22 joint name of index 0..21 ("pelvis", ..., "right_wrist"), NULL outside. */
const char* ap_joint_name(int index);
/* Parent joint index (-1 for the pelvis, -2 outside 0..21). */
int ap_joint_parent(int index);

#ifdef __cplusplus
}
#endif

#endif /* AVATARPOSER_H_ */
