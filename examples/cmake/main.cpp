// A C++ program on the installed avatarposer, built by examples/cmake/CMakeLists.txt: an engine
// from the weights file given, one second of a standing user's trackers, the head joint printed.
// Exits 1 on any failure.
#include <avatarposer/avatarposer.h>

#include <cmath>
#include <cstdio>

int main(int argc, char** argv) {
  if (argc != 2) {
    std::fprintf(stderr, "usage: %s MODEL.safetensors\n", argv[0]);
    return 1;
  }
  ap_options options;
  ap_options_default(&options);
  char error[512] = "";
  ap_engine* engine = ap_engine_create(argv[1], &options, error, sizeof error);
  if (!engine) {
    std::fprintf(stderr, "ap_engine_create: %s\n", error);
    return 1;
  }
  const float rest[3][3] = {{0.0f, 1.50f, 0.04f}, {0.20f, 1.00f, 0.25f}, {-0.20f, 1.00f, 0.25f}};
  ap_tracker trackers[3] = {};
  for (int k = 0; k < 90; ++k) {  // 1 s at 90 Hz
    for (int i = 0; i < 3; ++i) {
      for (int c = 0; c < 3; ++c) trackers[i].position[c] = rest[i][c];
      trackers[i].position[0] += 0.002f * static_cast<float>(k);
      trackers[i].rotation[0] = 1.0f;
      trackers[i].valid = 1;
    }
    if (ap_engine_push(engine, k / 90.0, trackers, 3) < 0) {
      std::fprintf(stderr, "ap_engine_push: %s\n", ap_engine_last_error(engine));
      ap_engine_destroy(engine);
      return 1;
    }
  }
  ap_pose pose;
  const int head = 15;  // ap_joint_name(15) is "head"
  const bool ok = ap_engine_get_pose(engine, &pose) == 0 && std::isfinite(pose.position[head][0]) &&
                  std::isfinite(pose.position[head][1]) && std::isfinite(pose.position[head][2]);
  if (ok) {
    std::printf("%s at (%.3f, %.3f, %.3f) m\n", ap_joint_name(head), pose.position[head][0],
                pose.position[head][1], pose.position[head][2]);
  } else {
    std::fprintf(stderr, "no finite pose: %s\n", ap_engine_last_error(engine));
  }
  ap_engine_destroy(engine);
  return ok ? 0 : 1;
}
