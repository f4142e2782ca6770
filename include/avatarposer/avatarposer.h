/* avatarposer: full-body pose from a VR headset and two hand controllers (AvatarPoser, ECCV
 * 2022), as a small C API for engines. Create an engine from a weights file, push the trackers'
 * poses each frame (any rate: they are resampled to the model's 60 Hz), read back the body's
 * 22 SMPL joints. No exceptions cross this API; every call that can fail returns a status and
 * leaves a message in ap_engine_last_error (or in the create call's error buffer).
 *
 * Coordinates: metres, right-handed, +Y up (OpenXR's stage space). Quaternions are (w, x, y, z).
 * Trackers, in order: head, left wrist, right wrist (then pelvis for a four-input model, which
 * then places the body on the pelvis tracker and bends the spine to the head's, unless ik is
 * AP_IK_OFF; a T-pose capture measures how that tracker is worn). Without
 * a calibration they are the poses of those joints, of an SMPL-sized body; with one
 * (ap_engine_set_calibration, or a T-pose capture: ap_engine_begin_tpose) they are the poses of
 * the devices (headset, controllers) of a user of any size.
 *
 * Threads: one thread at a time per ap_engine (or ap_multi); different handles are independent
 * and may be used on different threads at once. ap_options_default, ap_calibration_*,
 * ap_joint_name and ap_joint_parent are safe from any thread. */
#ifndef AVATARPOSER_H_
#define AVATARPOSER_H_

#include <stddef.h>

/* AP_API marks the library's functions. libavatarposer.so is built with hidden visibility and
 * exports these only; AP_STATIC (set by avatarposer-static.pc and the CMake target
 * avatarposer::avatarposer_static) leaves AP_API empty, for the static libavatarposer.a. */
#if defined(AP_STATIC)
#define AP_API
#elif defined(_WIN32) || defined(__CYGWIN__)
#ifdef AP_BUILDING_LIBRARY
#define AP_API __declspec(dllexport)
#else
#define AP_API __declspec(dllimport)
#endif
#elif defined(__GNUC__) || defined(__clang__)
#define AP_API __attribute__((visibility("default")))
#else
#define AP_API
#endif

#ifdef __cplusplus
extern "C" {
#endif

/* 2: ap_options.smoothing; 3: ap_options.precision, ap_multi; 4: struct_size fields,
 * ap_calibration, T-pose capture; 5: ap_coords, ap_convert_trackers, ap_convert_pose */
#define AP_API_VERSION 5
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

/* Structs that may grow start with struct_size: set it to sizeof the struct (the *_default calls
 * do), so that a library newer than the caller reads only the fields the caller knows. */
typedef struct ap_options {
  size_t struct_size;    /* sizeof(ap_options) */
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
AP_API void ap_options_default(ap_options* options);

/* How the trackers relate to the user's body. Per tracker (head, left, right, pelvis): joint
 * rotation = device rotation * device_rotation, joint position = device position + joint
 * rotation * device_offset. The user's size scales the input to SMPL's about the floor
 * (ap_options.floor_y) and the body back; the arms are stretched to meet SMPL's span. */
typedef struct ap_calibration {
  size_t struct_size;          /* sizeof(ap_calibration) */
  double head_height;          /* the head joint's height above the floor, m; 0: unknown (the
                                  user is SMPL-sized: 1.50 m); else in [0.3, 3] */
  double wrist_span;           /* wrist joint to wrist joint in a T-pose, m; 0: the arms scale with
                                  the height; else in [0.2, 3.5] */
  float device_rotation[4][4]; /* w, x, y, z */
  float device_offset[4][3];   /* in the joint's frame, metres, each under 1 m */
} ap_calibration;

/* None: identity rotations, zero offsets, size unknown (the trackers are the joints). */
AP_API void ap_calibration_default(ap_calibration* calibration);
/* The devices' estimated offsets (docs/serve.md): the head joint 7 cm below and 9 cm behind an
 * OpenXR view pose, the wrists 10 cm from an OpenXR grip pose (/input/grip/pose) towards the
 * elbow, the grip's axes turned onto the wrist's; size unknown. */
AP_API void ap_calibration_xr_devices(ap_calibration* calibration);
/* The same head, with tracked hands instead of controllers: the wrists are the OpenXR / WebXR
 * hand joint "wrist" poses (XR_EXT_hand_tracking, XRHand), turned onto SMPL's wrist axes, no
 * offset; size unknown. */
AP_API void ap_calibration_xr_hands(ap_calibration* calibration);
/* Sets the size from a standing height and a fingertip-to-fingertip arm span (0: unknown).
 * Returns 0, or -1 (nothing changed) for a height outside (0.5, 3) m or a span outside
 * (0.5, 3.5) m. */
AP_API int ap_calibration_set_stature(ap_calibration* calibration, double stature_m,
                                      double arm_span_m);

/* Loads a weights file; NULL on failure, with the reason in error[0..error_size). options may
 * be NULL for the defaults. */
AP_API ap_engine* ap_engine_create(const char* weights_path, const ap_options* options, char* error,
                                   size_t error_size);
AP_API void ap_engine_destroy(ap_engine* engine);

/* Number of trackers the model takes (3 or 4). */
AP_API int ap_engine_num_trackers(const ap_engine* engine);

/* Pushes one frame of num_trackers trackers at time_s (seconds, increasing). Returns the number
 * of model frames it produced (0 when it is not yet time for one, or the timestamp did not
 * increase), or -1 on a usage error (see ap_engine_last_error). */
AP_API int ap_engine_push(ap_engine* engine, double time_s, const ap_tracker* trackers,
                          int num_trackers);

/* The latest body. Returns 0, or -1 when no frame has been produced yet. */
AP_API int ap_engine_get_pose(const ap_engine* engine, ap_pose* pose);

/* Starts a new stream (the next frames use growing windows). */
AP_API void ap_engine_reset(ap_engine* engine);

/* The message of the last failed call on this engine ("" when none). */
AP_API const char* ap_engine_last_error(const ap_engine* engine);

/* Uses calibration from now on (NULL: none) and restarts the stream. Returns 0, or -1 for values
 * out of range (see ap_engine_last_error). */
AP_API int ap_engine_set_calibration(ap_engine* engine, const ap_calibration* calibration);
/* The calibration in use (a T-pose capture's result included). Returns 0, or -1 for NULL
 * arguments or a struct_size this library does not know. */
AP_API int ap_engine_get_calibration(const ap_engine* engine, ap_calibration* calibration);

/* T-pose capture: the frames pushed over the next `seconds` (by their timestamps) are taken
 * while the user stands upright, arms straight out to the sides, palms down; they produce no
 * bodies. Then the device rotations and the user's size are measured from them, starting from
 * the calibration in use, and the stream restarts. Returns 0, or -1 for seconds outside
 * (0, 60]. */
AP_API int ap_engine_begin_tpose(ap_engine* engine, double seconds);
typedef enum ap_tpose_state {
  AP_TPOSE_NONE = 0,      /* no capture started */
  AP_TPOSE_CAPTURING = 1, /* frames are being taken */
  AP_TPOSE_DONE = 2,      /* the calibration is measured and in use */
  AP_TPOSE_FAILED = 3     /* not a usable T-pose: the calibration was kept */
} ap_tpose_state;
/* The capture's state; *message (may be NULL) gets what was measured, or why it failed. The
 * message stays valid until the next call on this engine. */
AP_API ap_tpose_state ap_engine_tpose_state(const ap_engine* engine, const char** message);

/* Many users on one model (a server animating a crowd): each user has an engine of its own
 * (resampling, lost tracking, filter, IK), and the network steps of all users with a frame due
 * run together, one matrix product per layer. Each user's bodies are those an ap_engine of its
 * own would give. Users are 0..max_users-1: a user joins by pushing, and leaves (or starts
 * over) with ap_multi_reset_user. One thread at a time per ap_multi. */
typedef struct ap_multi ap_multi;

AP_API ap_multi* ap_multi_create(const char* weights_path, const ap_options* options, int max_users,
                                 char* error, size_t error_size);
AP_API void ap_multi_destroy(ap_multi* multi);
AP_API int ap_multi_num_trackers(const ap_multi* multi);

/* Pushes one frame for each of count distinct users: users[i] at times_s[i], its trackers at
 * trackers[i * num_trackers ...]. Returns the model frames produced in all (each user's latest
 * body via ap_multi_get_pose), or -1 on a usage error, pushing nothing. */
AP_API int ap_multi_push(ap_multi* multi, int count, const int* users, const double* times_s,
                         const ap_tracker* trackers, int num_trackers);
/* User's latest body: 0, or -1 when it has none yet or user is out of range. */
AP_API int ap_multi_get_pose(const ap_multi* multi, int user, ap_pose* pose);
AP_API void ap_multi_reset_user(ap_multi* multi, int user);
AP_API const char* ap_multi_last_error(const ap_multi* multi);
/* A user's calibration and T-pose capture, as the ap_engine calls above; -1 (and AP_TPOSE_NONE)
 * also for a user out of range. */
AP_API int ap_multi_set_calibration(ap_multi* multi, int user, const ap_calibration* calibration);
AP_API int ap_multi_get_calibration(const ap_multi* multi, int user, ap_calibration* calibration);
AP_API int ap_multi_begin_tpose(ap_multi* multi, int user, double seconds);
AP_API ap_tpose_state ap_multi_tpose_state(const ap_multi* multi, int user, const char** message);

/* Other coordinate conventions for the input and the output (the API frame is SMPL's, above):
 *   AP_COORDS_SMPL:   the API frame itself (no change);
 *   AP_COORDS_OPENXR: right-handed, +Y up, -Z forward: a half turn about +Y, p -> (-x, y, -z),
 *                     q -> (w, -x, y, -z) (an HMD with identity orientation looks along the API
 *                     frame's +Z, the way a body at rest faces);
 *   AP_COORDS_UNITY:  left-handed, +Y up, +Z forward: a mirror of X, p -> (-x, y, z),
 *                     q -> (w, x, -y, -z).
 * Each map is its own inverse: the same call converts into the API frame and out of it. */
typedef enum ap_coords { AP_COORDS_SMPL = 0, AP_COORDS_OPENXR = 1, AP_COORDS_UNITY = 2 } ap_coords;
/* Converts count trackers in place between `coords` and the API frame (positions as points,
 * rotations by the same map; valid unchanged). Returns 0, or -1 (nothing changed) for an unknown
 * coords, trackers NULL with count > 0, or count < 0. */
AP_API int ap_convert_trackers(ap_coords coords, ap_tracker* trackers, int count);
/* Converts a body in place between the API frame and `coords`: the joint positions and
 * root_translation as points, every local and global rotation by the same map (the local
 * rotations still compose to the global ones). pelvis = trans + rest pelvis holds in the API
 * frame; converted, the rest pelvis is converted too. Returns 0, or -1 (nothing changed) for an
 * unknown coords or pose NULL. */
AP_API int ap_convert_pose(ap_coords coords, ap_pose* pose);

/* SMPL-22 joint name of index 0..21 ("pelvis", ..., "right_wrist"), NULL outside. */
AP_API const char* ap_joint_name(int index);
/* Parent joint index (-1 for the pelvis, -2 outside 0..21). */
AP_API int ap_joint_parent(int index);

#ifdef __cplusplus
}
#endif

#endif /* AVATARPOSER_H_ */
