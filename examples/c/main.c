/* avatarposer's C API from plain C99: an engine from a weights file, two seconds of synthetic
 * head and controller poses, the body read back; then two users on one ap_multi. Exits 1 on any
 * failure. Build against an installed library (README, "The C API"):
 *   cc -std=c99 main.c $(pkg-config --cflags --libs avatarposer) -o avatarposer-example
 *   ./avatarposer-example models/avatarposer.safetensors */
#include <avatarposer/avatarposer.h>
#include <math.h>
#include <stdio.h>
#include <string.h>

#define RATE_HZ 90 /* the trackers' rate; the engine resamples to the model's 60 Hz */

/* A triangle wave in [-1, 1] of period 1 s (no libm needed). */
static double Wave(double t) {
  double u = t - (double)(long)t;
  return u < 0.5 ? 4.0 * u - 1.0 : 3.0 - 4.0 * u;
}

/* Standing, swaying a little, hands in front at waist height; identity orientations. */
static void Trackers(double t, double x_offset, ap_tracker trackers[3]) {
  static const float rest[3][3] = {
      {0.0f, 1.50f, 0.04f}, {0.20f, 1.00f, 0.25f}, {-0.20f, 1.00f, 0.25f}};
  int i, c;
  for (i = 0; i < 3; ++i) {
    for (c = 0; c < 3; ++c) trackers[i].position[c] = rest[i][c];
    trackers[i].position[0] += (float)(x_offset + 0.05 * Wave(t));
    trackers[i].position[1] += (float)(0.02 * Wave(2.0 * t));
    trackers[i].rotation[0] = 1.0f;
    trackers[i].rotation[1] = trackers[i].rotation[2] = trackers[i].rotation[3] = 0.0f;
    trackers[i].valid = 1;
  }
}

static int HeadJoint(void) {
  int j;
  for (j = 0; j < AP_NUM_JOINTS; ++j) {
    if (strcmp(ap_joint_name(j), "head") == 0) return j;
  }
  return -1;
}

static int PoseIsFinite(const ap_pose* pose) {
  int j, c;
  for (j = 0; j < AP_NUM_JOINTS; ++j) {
    for (c = 0; c < 3; ++c) {
      if (!isfinite(pose->position[j][c])) return 0;
    }
  }
  return 1;
}

static int RunEngine(const char* weights, int head) {
  char error[512] = "";
  ap_options options;
  ap_calibration calibration;
  ap_tracker trackers[3];
  ap_pose pose;
  ap_engine* engine;
  int k, produced = 0;

  ap_options_default(&options); /* sets options.struct_size */
  options.ik = AP_IK_ANALYTIC;
  engine = ap_engine_create(weights, &options, error, sizeof error);
  if (!engine) {
    fprintf(stderr, "ap_engine_create: %s\n", error);
    return 1;
  }
  if (ap_engine_num_trackers(engine) != 3) {
    fprintf(stderr, "%s: a %d-tracker model; this example drives 3\n", weights,
            ap_engine_num_trackers(engine));
    ap_engine_destroy(engine);
    return 1;
  }
  ap_calibration_default(&calibration); /* the trackers are the joints */
  if (ap_calibration_set_stature(&calibration, 1.75, 0.0) != 0 ||
      ap_engine_set_calibration(engine, &calibration) != 0) {
    fprintf(stderr, "calibration: %s\n", ap_engine_last_error(engine));
    ap_engine_destroy(engine);
    return 1;
  }
  for (k = 0; k < 2 * RATE_HZ; ++k) {
    const double t = (double)k / RATE_HZ;
    int n;
    Trackers(t, 0.0, trackers);
    n = ap_engine_push(engine, t, trackers, 3);
    if (n < 0) {
      fprintf(stderr, "ap_engine_push: %s\n", ap_engine_last_error(engine));
      ap_engine_destroy(engine);
      return 1;
    }
    produced += n;
  }
  if (produced < 100 || ap_engine_get_pose(engine, &pose) != 0 || !PoseIsFinite(&pose)) {
    fprintf(stderr, "engine: %d frames, no finite pose (%s)\n", produced,
            ap_engine_last_error(engine));
    ap_engine_destroy(engine);
    return 1;
  }
  printf("engine: %d frames at 60 Hz; t = %.3f s, head at (%.3f, %.3f, %.3f) m\n", produced,
         pose.time, pose.position[head][0], pose.position[head][1], pose.position[head][2]);
  ap_engine_destroy(engine);
  return 0;
}

static int RunMulti(const char* weights, int head) {
  char error[512] = "";
  ap_multi* multi = ap_multi_create(weights, NULL, 2, error, sizeof error);
  const int users[2] = {0, 1};
  ap_tracker trackers[2 * 3];
  double times[2];
  ap_pose pose;
  int k, u;
  if (!multi) {
    fprintf(stderr, "ap_multi_create: %s\n", error);
    return 1;
  }
  for (k = 0; k < RATE_HZ; ++k) {
    times[0] = times[1] = (double)k / RATE_HZ;
    Trackers(times[0], -0.5, trackers); /* user 0 half a metre to the right, user 1 left */
    Trackers(times[1], 0.5, trackers + 3);
    if (ap_multi_push(multi, 2, users, times, trackers, 3) < 0) {
      fprintf(stderr, "ap_multi_push: %s\n", ap_multi_last_error(multi));
      ap_multi_destroy(multi);
      return 1;
    }
  }
  for (u = 0; u < 2; ++u) {
    if (ap_multi_get_pose(multi, u, &pose) != 0 || !PoseIsFinite(&pose)) {
      fprintf(stderr, "multi: user %d has no finite pose\n", u);
      ap_multi_destroy(multi);
      return 1;
    }
    printf("multi: user %d head at (%.3f, %.3f, %.3f) m\n", u, pose.position[head][0],
           pose.position[head][1], pose.position[head][2]);
  }
  ap_multi_destroy(multi);
  return 0;
}

int main(int argc, char** argv) {
  const int head = HeadJoint();
  if (argc != 2) {
    fprintf(stderr, "usage: %s MODEL.safetensors\n", argv[0]);
    return 1;
  }
  if (head < 0) {
    fprintf(stderr, "no joint named head\n");
    return 1;
  }
  printf("avatarposer C API %d, %d joints\n", AP_API_VERSION, AP_NUM_JOINTS);
  if (RunEngine(argv[1], head) != 0 || RunMulti(argv[1], head) != 0) return 1;
  printf("ok\n");
  return 0;
}
