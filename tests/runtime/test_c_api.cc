// The C API end to end on a small random network: create, push, read the pose; and every way
// to misuse it returns an error instead of crashing.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <string>

#include "../file_fixtures.h"
#include "avatarposer/avatarposer.h"
#include "core/rotation.h"
#include "network_fixture.h"

namespace ap {
namespace {

std::string SmallModel() {
  const NetworkConfig c = test::WithArch<NetworkConfig>(test::SmallArch(Variant::kPaper));
  const std::string path = test::ScratchDir() / "ap_c_api_small.safetensors";
  WriteTensors(path, RandomTensors(c, 5), ConfigJson(c));
  return path;
}

void RestTrackers(ap_tracker t[3], float x) {
  const float pos[3][3] = {{0.005f, 1.5f, 0.04f}, {0.68f, 1.37f, -0.04f}, {-0.68f, 1.37f, -0.05f}};
  for (int i = 0; i < 3; ++i) {
    for (int c = 0; c < 3; ++c) t[i].position[c] = pos[i][c];
    t[i].position[0] += x;
    t[i].rotation[0] = 1;
    t[i].rotation[1] = t[i].rotation[2] = t[i].rotation[3] = 0;
    t[i].valid = 1;
  }
}

TEST(CApi, CreatePushAndReadThePose) {
  char err[256] = "x";
  ap_engine* e = ap_engine_create(SmallModel().c_str(), nullptr, err, sizeof err);
  ASSERT_NE(e, nullptr) << err;
  EXPECT_STREQ(err, "");
  EXPECT_EQ(ap_engine_num_trackers(e), 3);
  ap_pose pose;
  EXPECT_EQ(ap_engine_get_pose(e, &pose), -1);  // nothing pushed yet
  ap_tracker t[3];
  int produced = 0;
  for (int k = 0; k < 90; ++k) {  // 1 s at 90 Hz
    RestTrackers(t, 0.01f * static_cast<float>(k));
    const int n = ap_engine_push(e, k / 90.0, t, 3);
    ASSERT_GE(n, 0) << ap_engine_last_error(e);
    produced += n;
  }
  EXPECT_EQ(produced, 60);  // resampled to 60 Hz: frames at 0, 1/60, ..., 59/60
  ASSERT_EQ(ap_engine_get_pose(e, &pose), 0);
  EXPECT_NEAR(pose.time, 59.0 / 60, 1e-9);
  // The head joint sits on the head tracker; the analytic IK puts the wrists on theirs when
  // they are in reach (a random network's arms may not reach: only check finiteness then).
  // At 59/60 s the head tracker, moving 0.9 m/s, is interpolated to x = 0.005 + 0.885.
  EXPECT_NEAR(pose.position[15][0], 0.89f, 1e-5f);
  EXPECT_NEAR(pose.position[15][1], t[0].position[1], 1e-5f);
  EXPECT_NEAR(pose.position[15][2], t[0].position[2], 1e-5f);
  for (int j = 0; j < AP_NUM_JOINTS; ++j) {
    const float* q = pose.local_rotation[j];
    EXPECT_NEAR(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3], 1.0f, 1e-4f);
    for (int c = 0; c < 3; ++c) EXPECT_TRUE(std::isfinite(pose.position[j][c]));
  }
  EXPECT_STREQ(ap_joint_name(15), "head");
  EXPECT_EQ(ap_joint_parent(21), 19);
  EXPECT_EQ(ap_joint_name(AP_NUM_JOINTS), nullptr);
  EXPECT_EQ(ap_joint_parent(-1), -2);
  ap_engine_reset(e);
  ap_engine_destroy(e);
}

TEST(CApi, MisuseReturnsErrors) {
  char err[256];
  EXPECT_EQ(ap_engine_create("/nonexistent/model.safetensors", nullptr, err, sizeof err), nullptr);
  EXPECT_NE(std::string(err).find("/nonexistent/model.safetensors"), std::string::npos) << err;
  EXPECT_EQ(ap_engine_create(nullptr, nullptr, err, sizeof err), nullptr);
  // A truncated weights file.
  const std::string good = SmallModel(), bad = test::ScratchDir() / "ap_c_api_trunc.safetensors";
  {
    const std::string bytes = test::Slurp(good);
    std::ofstream(bad, std::ios::binary) << bytes.substr(0, bytes.size() / 2);
  }
  EXPECT_EQ(ap_engine_create(bad.c_str(), nullptr, err, sizeof err), nullptr);
  EXPECT_GT(std::string(err).size(), 10u);
  ap_engine* no_buffer = ap_engine_create(good.c_str(), nullptr, nullptr, 0);  // no error buffer
  EXPECT_NE(no_buffer, nullptr);
  ap_engine_destroy(no_buffer);
  ap_options o;
  ap_options_default(&o);
  o.ease_s = -1;
  EXPECT_EQ(ap_engine_create(good.c_str(), &o, err, sizeof err), nullptr);
  ap_options_default(&o);
  EXPECT_EQ(o.smoothing, 1);
  o.smoothing = 2;
  EXPECT_EQ(ap_engine_create(good.c_str(), &o, err, sizeof err), nullptr);
  EXPECT_NE(std::string(err).find("smoothing must be 0"), std::string::npos) << err;
  o.smoothing = 0;
  EXPECT_EQ(o.floor, 0);
  o.floor = 3;
  EXPECT_EQ(ap_engine_create(good.c_str(), &o, err, sizeof err), nullptr);
  EXPECT_NE(std::string(err).find("floor must be 0"), std::string::npos) << err;
  o.floor = 1;
  o.floor_y = std::nan("");
  EXPECT_EQ(ap_engine_create(good.c_str(), &o, err, sizeof err), nullptr);
  EXPECT_NE(std::string(err).find("floor_y must be"), std::string::npos) << err;
  o.floor_y = -0.5;
  ap_engine* raw = ap_engine_create(good.c_str(), &o, err, sizeof err);
  EXPECT_NE(raw, nullptr) << err;
  ap_engine_destroy(raw);
  o.floor = 2;  // and planted feet
  raw = ap_engine_create(good.c_str(), &o, err, sizeof err);
  EXPECT_NE(raw, nullptr) << err;
  ap_engine_destroy(raw);
  ap_engine* e = ap_engine_create(good.c_str(), nullptr, err, sizeof err);
  ASSERT_NE(e, nullptr);
  ap_tracker t[3];
  RestTrackers(t, 0);
  EXPECT_EQ(ap_engine_push(e, 0.0, t, 4), -1);  // wrong tracker count
  EXPECT_NE(std::string(ap_engine_last_error(e)).find("takes 3 trackers"), std::string::npos);
  EXPECT_EQ(ap_engine_push(e, 0.0, nullptr, 3), -1);
  EXPECT_EQ(ap_engine_push(nullptr, 0.0, t, 3), -1);
  t[0].rotation[0] = NAN;  // a NaN quaternion: held, not crashed on
  EXPECT_EQ(ap_engine_push(e, 0.0, t, 3), 1);
  ap_pose pose;
  ASSERT_EQ(ap_engine_get_pose(e, &pose), 0);
  EXPECT_EQ(pose.tracking, 0);
  EXPECT_EQ(ap_engine_get_pose(nullptr, &pose), -1);
  ap_engine_destroy(e);
  ap_engine_destroy(nullptr);
}

TEST(CApi, OptionsOfAnotherSizeAreRefused) {
  char err[256];
  ap_options o;
  ap_options_default(&o);
  EXPECT_EQ(o.struct_size, sizeof(ap_options));
  o.struct_size = 12;
  EXPECT_EQ(ap_engine_create(SmallModel().c_str(), &o, err, sizeof err), nullptr);
  EXPECT_NE(std::string(err).find("ap_options.struct_size is 12"), std::string::npos) << err;
  EXPECT_EQ(ap_multi_create(SmallModel().c_str(), &o, 2, err, sizeof err), nullptr);
  EXPECT_NE(std::string(err).find("ap_options_default"), std::string::npos) << err;
}

// The coordinate conventions: each map as coords.h defines it, its own inverse, and a body
// read in OpenXR's convention from OpenXR trackers stands under the OpenXR head tracker, its
// local rotations composing to its global ones.
TEST(CApi, CoordsConvertTrackersAndPoses) {
  ap_tracker t[2];
  for (int i = 0; i < 2; ++i) {
    const float p[3] = {0.1f, 1.5f, -0.3f}, q[4] = {0.5f, 0.1f, -0.7f, 0.5f};
    std::copy(p, p + 3, t[i].position);
    std::copy(q, q + 4, t[i].rotation);
    t[i].valid = i;
  }
  ASSERT_EQ(ap_convert_trackers(AP_COORDS_OPENXR, t, 1), 0);  // the first only
  EXPECT_EQ(t[0].position[0], -0.1f);
  EXPECT_EQ(t[0].position[1], 1.5f);
  EXPECT_EQ(t[0].position[2], 0.3f);
  EXPECT_EQ(t[0].rotation[0], 0.5f);
  EXPECT_EQ(t[0].rotation[1], -0.1f);
  EXPECT_EQ(t[0].rotation[2], -0.7f);
  EXPECT_EQ(t[0].rotation[3], -0.5f);
  EXPECT_EQ(t[0].valid, 0);
  EXPECT_EQ(t[1].position[0], 0.1f);
  ASSERT_EQ(ap_convert_trackers(AP_COORDS_UNITY, t + 1, 1), 0);
  EXPECT_EQ(t[1].position[0], -0.1f);
  EXPECT_EQ(t[1].position[2], -0.3f);
  EXPECT_EQ(t[1].rotation[1], 0.1f);
  EXPECT_EQ(t[1].rotation[2], 0.7f);
  EXPECT_EQ(t[1].rotation[3], -0.5f);
  ASSERT_EQ(ap_convert_trackers(AP_COORDS_UNITY, t + 1, 1), 0);  // back
  EXPECT_EQ(t[1].position[0], 0.1f);
  EXPECT_EQ(t[1].rotation[2], -0.7f);
  ASSERT_EQ(ap_convert_trackers(AP_COORDS_SMPL, t, 2), 0);
  EXPECT_EQ(t[0].position[0], -0.1f);
  EXPECT_EQ(ap_convert_trackers(static_cast<ap_coords>(3), t, 1), -1);
  EXPECT_EQ(t[0].position[0], -0.1f);
  EXPECT_EQ(ap_convert_trackers(AP_COORDS_OPENXR, t, -1), -1);
  EXPECT_EQ(ap_convert_trackers(AP_COORDS_OPENXR, nullptr, 1), -1);
  EXPECT_EQ(ap_convert_trackers(AP_COORDS_OPENXR, nullptr, 0), 0);
  EXPECT_EQ(ap_convert_pose(AP_COORDS_OPENXR, nullptr), -1);

  char err[256];
  ap_engine* e = ap_engine_create(SmallModel().c_str(), nullptr, err, sizeof err);
  ASSERT_NE(e, nullptr) << err;
  ap_tracker xr[3];
  for (int k = 0; k < 30; ++k) {
    RestTrackers(xr, 0.01f * static_cast<float>(k));
    ASSERT_EQ(ap_convert_trackers(AP_COORDS_OPENXR, xr, 3), 0);  // now OpenXR trackers
    ap_tracker in[3];
    std::copy(xr, xr + 3, in);
    ASSERT_EQ(ap_convert_trackers(AP_COORDS_OPENXR, in, 3), 0);
    ASSERT_GE(ap_engine_push(e, k / 60.0, in, 3), 0) << ap_engine_last_error(e);
  }
  ap_pose api, pose;
  ASSERT_EQ(ap_engine_get_pose(e, &api), 0);
  pose = api;
  ASSERT_EQ(ap_convert_pose(static_cast<ap_coords>(3), &pose), -1);
  EXPECT_EQ(pose.position[15][0], api.position[15][0]);
  ASSERT_EQ(ap_convert_pose(AP_COORDS_OPENXR, &pose), 0);
  for (int c = 0; c < 3; ++c) EXPECT_NEAR(pose.position[15][c], xr[0].position[c], 1e-5f);
  EXPECT_EQ(pose.root_translation[0], -api.root_translation[0]);
  EXPECT_EQ(pose.root_translation[2], -api.root_translation[2]);
  auto quat = [](const float* q) { return Quat(q[0], q[1], q[2], q[3]); };
  for (int j = 0; j < AP_NUM_JOINTS; ++j) {
    const int parent = ap_joint_parent(j);
    const Quat composed = parent < 0
                              ? quat(pose.local_rotation[j])
                              : quat(pose.global_rotation[parent]) * quat(pose.local_rotation[j]);
    EXPECT_NEAR(std::abs(composed.dot(quat(pose.global_rotation[j]))), 1.0, 1e-5) << j;
  }
  ASSERT_EQ(ap_convert_pose(AP_COORDS_OPENXR, &pose), 0);  // back: the API's pose again
  for (int j = 0; j < AP_NUM_JOINTS; ++j)
    for (int c = 0; c < 4; ++c) EXPECT_EQ(pose.global_rotation[j][c], api.global_rotation[j][c]);
  ap_engine_destroy(e);
}

// Calibration through the C API: the values go in and come back, a bad one is refused, and a
// T-pose capture measures the user (here: joint poses of a body whose head is 1.5 m high).
TEST(CApi, CalibrationAndTPoseCapture) {
  char err[256];
  ap_engine* e = ap_engine_create(SmallModel().c_str(), nullptr, err, sizeof err);
  ASSERT_NE(e, nullptr) << err;
  ap_calibration c;
  ap_calibration_default(&c);
  EXPECT_EQ(c.struct_size, sizeof(ap_calibration));
  EXPECT_EQ(c.head_height, 0);
  EXPECT_EQ(c.device_rotation[1][0], 1.0f);
  EXPECT_EQ(ap_calibration_set_stature(&c, 0.2, 0), -1);
  EXPECT_EQ(c.head_height, 0);  // unchanged
  ASSERT_EQ(ap_calibration_set_stature(&c, 1.8, 0), 0);
  EXPECT_NEAR(c.head_height, 0.936 * 1.8 - 0.07, 1e-12);
  EXPECT_EQ(c.wrist_span, 0);
  ap_calibration xr;
  ap_calibration_xr_devices(&xr);
  EXPECT_NEAR(xr.device_offset[0][1], -0.07f, 1e-7f);
  EXPECT_NEAR(xr.device_offset[0][2], -0.09f, 1e-7f);
  EXPECT_NEAR(xr.device_offset[1][0], -0.10f, 1e-7f);
  ap_calibration hands;
  ap_calibration_xr_hands(&hands);
  EXPECT_NEAR(hands.device_offset[0][2], -0.09f, 1e-7f);  // the same headset
  EXPECT_EQ(hands.device_offset[1][0], 0.0f);             // the wrist joint is the wrist
  EXPECT_NEAR(hands.device_rotation[1][2], -std::sqrt(0.5f), 1e-7f);  // Ry(-90deg)
  EXPECT_NEAR(hands.device_rotation[2][2], std::sqrt(0.5f), 1e-7f);   // Ry(+90deg)

  ap_calibration bad = xr;
  bad.device_offset[1][0] = 5;
  EXPECT_EQ(ap_engine_set_calibration(e, &bad), -1);
  EXPECT_NE(std::string(ap_engine_last_error(e)).find("left device's offset"), std::string::npos)
      << ap_engine_last_error(e);
  bad = xr;
  bad.head_height = -1;
  EXPECT_EQ(ap_engine_set_calibration(e, &bad), -1);
  bad = xr;
  bad.struct_size = 8;
  EXPECT_EQ(ap_engine_set_calibration(e, &bad), -1);
  EXPECT_NE(std::string(ap_engine_last_error(e)).find("ap_calibration.struct_size"),
            std::string::npos);
  xr.head_height = 1.65;
  ASSERT_EQ(ap_engine_set_calibration(e, &xr), 0) << ap_engine_last_error(e);
  ap_calibration got;
  got.struct_size = 3;
  EXPECT_EQ(ap_engine_get_calibration(e, &got), -1);
  got.struct_size = sizeof got;
  ASSERT_EQ(ap_engine_get_calibration(e, &got), 0);
  EXPECT_EQ(got.head_height, 1.65);
  for (int i = 0; i < 4; ++i)
    for (int k = 0; k < 3; ++k) EXPECT_NEAR(got.device_offset[i][k], xr.device_offset[i][k], 1e-7f);
  ASSERT_EQ(ap_engine_set_calibration(e, nullptr), 0);  // none again
  ASSERT_EQ(ap_engine_get_calibration(e, &got), 0);
  EXPECT_EQ(got.head_height, 0);
  EXPECT_EQ(got.device_offset[0][1], 0.0f);

  const char* message = nullptr;
  EXPECT_EQ(ap_engine_tpose_state(e, &message), AP_TPOSE_NONE);
  EXPECT_EQ(ap_engine_begin_tpose(e, 0), -1);
  EXPECT_NE(std::string(ap_engine_last_error(e)).find("(0, 60]"), std::string::npos);
  ASSERT_EQ(ap_engine_begin_tpose(e, 0.1), 0);
  ap_tracker t[3];
  RestTrackers(t, 0);  // head 1.5 m above the floor, arms out, palms down
  int produced = 0;
  for (int k = 0; k < 6; ++k) produced += ap_engine_push(e, k / 60.0, t, 3);
  EXPECT_EQ(produced, 0);
  EXPECT_EQ(ap_engine_tpose_state(e, nullptr), AP_TPOSE_CAPTURING);
  EXPECT_EQ(ap_engine_push(e, 0.1, t, 3), 1);
  ASSERT_EQ(ap_engine_tpose_state(e, &message), AP_TPOSE_DONE) << message;
  EXPECT_NE(std::string(message).find("T-pose calibration from 6 frames"), std::string::npos)
      << message;
  ASSERT_EQ(ap_engine_get_calibration(e, &got), 0);
  EXPECT_NEAR(got.head_height, 1.5, 1e-6);
  EXPECT_NEAR(got.wrist_span, std::hypot(1.36, 0.01), 1e-6);
  ap_pose pose;
  ASSERT_EQ(ap_engine_get_pose(e, &pose), 0);
  EXPECT_NEAR(pose.position[15][1], 1.5f, 1e-5f);  // the body at the user's size
  EXPECT_EQ(ap_engine_set_calibration(nullptr, &xr), -1);
  EXPECT_EQ(ap_engine_tpose_state(nullptr, &message), AP_TPOSE_NONE);
  EXPECT_STREQ(message, "no engine");
  ap_engine_destroy(e);
}

}  // namespace
}  // namespace ap
