// EngineGroup and ap_multi: many users on one network give each user exactly the bodies of an
// engine of its own, while users join late, send at different rates, lose tracking, pause past
// the reset gap and leave; and misuse is refused without pushing anything.
#include <gtest/gtest.h>

#include <cmath>
#include <string>
#include <vector>

#include "../file_fixtures.h"
#include "avatarposer/avatarposer.h"
#include "core/error.h"
#include "core/skeleton.h"
#include "network_fixture.h"
#include "runtime/calibration.h"
#include "runtime/engine_group.h"
#include "runtime/network_model.h"

namespace ap {
namespace {

constexpr int J = smpl::kNumJoints;

std::string GroupModel() {
  NetworkConfig c = TinyConfig(Variant::kStreaming);
  c.d_model = 16;
  c.heads = 2;
  c.ff = 32;
  c.layers = 2;
  c.window = 8;
  const std::string path = test::ScratchDir() / "ap_engine_group.safetensors";
  WriteTensors(path, RandomTensors(c, 41), ConfigJson(c));
  return path;
}

// User u's trackers at time t: a body swaying at its own pace, tracking lost for a while.
TrackerFrame UserFrame(int u, double t) {
  TrackerFrame f;
  f.time = t;
  const double s = std::sin(t * (1.0 + 0.3 * u));
  const Vec3 pos[3] = {{0.0, 1.6, 0.0}, {0.3, 1.1, 0.2}, {-0.3, 1.1, 0.2}};
  for (int i = 0; i < 3; ++i) {
    f.trackers[i].position = pos[i] + Vec3(0.1 * s + u, 0.02 * s, 0.05 * i * s);
    f.trackers[i].rotation = Quat(Eigen::AngleAxisd(0.4 * s * (i + 1), Vec3::UnitY()));
    f.trackers[i].valid = !(u == 2 && t > 0.3 && t < 0.5 && i == 1);
  }
  return f;
}

void ExpectSameBody(const BodyPose& a, const BodyPose& b, const std::string& where) {
  ASSERT_EQ(a.time, b.time) << where;
  ASSERT_EQ(a.tracking, b.tracking) << where;
  for (int j = 0; j < J; ++j) ASSERT_EQ(a.local[j], b.local[j]) << where << " joint " << j;
  for (int j = 0; j < J; ++j) ASSERT_EQ(a.position[j], b.position[j]) << where << " joint " << j;
}

TEST(EngineGroup, EachUserGetsTheBodiesOfAnEngineOfItsOwn) {
  for (kernels::Precision p : {kernels::Precision::kF32, kernels::Precision::kInt8}) {
    LoadOptions o;
    o.precision = p;
    const PoseNetwork net = PoseNetwork::Load(GroupModel(), o);
    const int users = 4;
    EngineGroup group(net, users);
    std::vector<std::unique_ptr<PoseEngine>> alone;
    for (int u = 0; u < users; ++u)
      alone.push_back(std::make_unique<PoseEngine>(std::make_unique<NetworkFrameModel>(net)));
    // 3 s at 90 Hz. User u sends every (u + 1)-th tick (90, 45, 30, 22.5 Hz: 0 to 3 model
    // frames per push), user 1 joins at 0.5 s, user 3 pauses 2.5 s (> reset gap) from 0.2 s,
    // user 0 leaves at 2 s and rejoins at 2.5 s.
    int produced = 0;
    for (int k = 0; k < 270; ++k) {
      const double t = k / 90.0;
      std::vector<int> who;
      std::vector<TrackerFrame> frames;
      for (int u = 0; u < users; ++u) {
        if (k % (u + 1) != 0 || (u == 1 && t < 0.5) || (u == 3 && t > 0.2 && t < 2.7) ||
            (u == 0 && t >= 2.0 && t < 2.5))
          continue;
        if (u == 0 && k == 225) {  // rejoins: a new stream
          group.Reset(0);
          alone[0]->Reset();
        }
        who.push_back(u);
        frames.push_back(UserFrame(u, t));
      }
      int want = 0;
      for (std::size_t i = 0; i < who.size(); ++i) want += alone[who[i]]->Push(frames[i]);
      ASSERT_EQ(group.Push(who.data(), frames.data(), static_cast<int>(who.size())), want) << k;
      produced += want;
      for (int u : who) {
        const auto& a = group.engine(u).produced();
        const auto& b = alone[u]->produced();
        ASSERT_EQ(a.size(), b.size());
        for (std::size_t i = 0; i < a.size(); ++i)
          ExpectSameBody(a[i], b[i], "user " + std::to_string(u) + " tick " + std::to_string(k));
      }
    }
    EXPECT_GT(produced, 300);
    EXPECT_EQ(group.engine(3).stats().resets, 1);
    EXPECT_GT(group.engine(2).stats().invalid_samples, 0);
  }
}

TEST(EngineGroup, RefusesMisuseAndPushesNothing) {
  const PoseNetwork net = PoseNetwork::Load(GroupModel());
  EngineGroup group(net, 2);
  const int twice[2] = {1, 1}, out_of_range[1] = {2};
  const TrackerFrame f[2] = {UserFrame(0, 0), UserFrame(1, 0)};
  EXPECT_NE(ErrorOf([&] { group.Push(twice, f, 2); }).find("user 1 is named twice"),
            std::string::npos);
  EXPECT_NE(ErrorOf([&] { group.Push(out_of_range, f, 1); }).find("user 2 is not in 0..1"),
            std::string::npos);
  EXPECT_NE(ErrorOf([&] { group.Push(twice, f, 3); }).find("at most 2"), std::string::npos);
  EXPECT_EQ(group.engine(1).stats().frames_in, 0);
  EXPECT_NE(ErrorOf([&] { EngineGroup(net, 0); }).find("max_users 0"), std::string::npos);
}

// A frame's three trackers as the C API takes them.
void CTrackers(const TrackerFrame& f, ap_tracker* t) {
  for (int j = 0; j < 3; ++j) {
    for (int c = 0; c < 3; ++c) t[j].position[c] = static_cast<float>(f.trackers[j].position[c]);
    const Quat& q = f.trackers[j].rotation;
    t[j].rotation[0] = static_cast<float>(q.w());
    t[j].rotation[1] = static_cast<float>(q.x());
    t[j].rotation[2] = static_cast<float>(q.y());
    t[j].rotation[3] = static_cast<float>(q.z());
    t[j].valid = f.trackers[j].valid;
  }
}

TEST(CApiMulti, PushesManyUsersAndMatchesSingleEngines) {
  const std::string path = GroupModel();
  char err[256] = "x";
  ap_options o;
  ap_options_default(&o);
  o.precision = AP_PRECISION_BF16;
  ap_multi* m = ap_multi_create(path.c_str(), &o, 3, err, sizeof err);
  ASSERT_NE(m, nullptr) << err;
  EXPECT_EQ(ap_multi_num_trackers(m), 3);
  ap_engine* e[3];
  for (auto& x : e) {
    x = ap_engine_create(path.c_str(), &o, err, sizeof err);
    ASSERT_NE(x, nullptr) << err;
  }
  ap_pose pm, pe;
  EXPECT_EQ(ap_multi_get_pose(m, 0, &pm), -1);
  for (int k = 0; k < 120; ++k) {
    const int users[3] = {2, 0, 1};
    ap_tracker t[9];
    double times[3];
    for (int i = 0; i < 3; ++i) {
      const TrackerFrame f = UserFrame(users[i], k / 72.0);
      times[i] = f.time;
      CTrackers(f, t + 3 * i);
    }
    int want = 0;
    for (int i = 0; i < 3; ++i) want += ap_engine_push(e[users[i]], times[i], t + 3 * i, 3);
    ASSERT_EQ(ap_multi_push(m, 3, users, times, t, 3), want) << ap_multi_last_error(m);
  }
  for (int u = 0; u < 3; ++u) {
    ASSERT_EQ(ap_multi_get_pose(m, u, &pm), 0);
    ASSERT_EQ(ap_engine_get_pose(e[u], &pe), 0);
    EXPECT_EQ(pm.time, pe.time);
    for (int j = 0; j < AP_NUM_JOINTS; ++j)
      for (int c = 0; c < 3; ++c) EXPECT_EQ(pm.position[j][c], pe.position[j][c]) << u << " " << j;
  }
  // Each user has a calibration of its own: user 1 at 1.2 x SMPL's size gives the body of an
  // engine with that calibration, user 0 keeps none.
  ap_calibration cal;
  ap_calibration_default(&cal);
  cal.head_height = 1.2 * Smpl22Size().head_height;
  ASSERT_EQ(ap_multi_set_calibration(m, 1, &cal), 0) << ap_multi_last_error(m);
  ASSERT_EQ(ap_engine_set_calibration(e[1], &cal), 0);
  ap_calibration got;
  got.struct_size = sizeof got;
  ASSERT_EQ(ap_multi_get_calibration(m, 0, &got), 0);
  EXPECT_EQ(got.head_height, 0);
  ASSERT_EQ(ap_multi_get_calibration(m, 1, &got), 0);
  EXPECT_EQ(got.head_height, cal.head_height);
  for (int k = 0; k < 30; ++k) {
    const int users[2] = {0, 1};
    ap_tracker t[6];
    double times[2];
    for (int i = 0; i < 2; ++i) {
      const TrackerFrame f = UserFrame(0, 2.0 + k / 60.0);
      times[i] = f.time;
      CTrackers(f, t + 3 * i);
    }
    ASSERT_GE(ap_multi_push(m, 2, users, times, t, 3), 0) << ap_multi_last_error(m);
    for (int i = 0; i < 2; ++i) ap_engine_push(e[users[i]], times[i], t + 3 * i, 3);
  }
  ap_pose p1;
  ASSERT_EQ(ap_multi_get_pose(m, 0, &pm), 0);
  ASSERT_EQ(ap_multi_get_pose(m, 1, &p1), 0);
  ASSERT_EQ(ap_engine_get_pose(e[1], &pe), 0);
  for (int j = 0; j < AP_NUM_JOINTS; ++j)
    for (int c = 0; c < 3; ++c) EXPECT_EQ(p1.position[j][c], pe.position[j][c]) << j;
  EXPECT_GT(std::abs(p1.position[10][1] - pm.position[10][1]), 0.01);  // scaled about the floor
  EXPECT_EQ(ap_multi_begin_tpose(m, 2, 0.5), 0);
  EXPECT_EQ(ap_multi_tpose_state(m, 2, nullptr), AP_TPOSE_CAPTURING);
  EXPECT_EQ(ap_multi_begin_tpose(m, 3, 0.5), -1);
  EXPECT_NE(
      std::string(ap_multi_last_error(m)).find("ap_multi_begin_tpose: user 3 is outside 0..2"),
      std::string::npos)
      << ap_multi_last_error(m);
  const char* message = nullptr;
  EXPECT_EQ(ap_multi_tpose_state(m, 7, &message), AP_TPOSE_NONE);
  EXPECT_STREQ(message, "no such user");
  EXPECT_EQ(ap_multi_set_calibration(m, -1, &cal), -1);
  EXPECT_NE(std::string(ap_multi_last_error(m)).find("user -1"), std::string::npos);
  EXPECT_EQ(ap_multi_get_calibration(m, 5, &got), -1);
  EXPECT_NE(std::string(ap_multi_last_error(m)).find("ap_multi_get_calibration: user 5"),
            std::string::npos);

  // Misuse: an error, not a crash.
  const int bad[2] = {0, 0};
  const double times[2] = {10, 10};
  ap_tracker t[6] = {};
  EXPECT_EQ(ap_multi_push(m, 2, bad, times, t, 3), -1);
  EXPECT_NE(std::string(ap_multi_last_error(m)).find("named twice"), std::string::npos);
  EXPECT_EQ(ap_multi_push(m, 1, bad, times, t, 4), -1);
  EXPECT_NE(std::string(ap_multi_last_error(m)).find("takes 3 trackers"), std::string::npos);
  EXPECT_EQ(ap_multi_push(m, 1, nullptr, times, t, 3), -1);
  EXPECT_EQ(ap_multi_push(m, 4, bad, times, t, 3), -1);
  EXPECT_EQ(ap_multi_push(nullptr, 1, bad, times, t, 3), -1);
  EXPECT_EQ(ap_multi_get_pose(m, 3, &pm), -1);
  EXPECT_EQ(ap_multi_get_pose(m, -1, &pm), -1);
  ap_multi_reset_user(m, 0);
  ap_multi_reset_user(m, 99);  // ignored
  ap_multi_reset_user(nullptr, 0);
  EXPECT_EQ(ap_multi_create(path.c_str(), &o, 0, err, sizeof err), nullptr);
  EXPECT_NE(std::string(err).find("max_users"), std::string::npos);
  o.precision = 7;
  EXPECT_EQ(ap_multi_create(path.c_str(), &o, 2, err, sizeof err), nullptr);
  EXPECT_NE(std::string(err).find("precision"), std::string::npos);
  EXPECT_EQ(ap_engine_create(path.c_str(), &o, err, sizeof err), nullptr);
  EXPECT_NE(std::string(err).find("ap_engine_create: precision"), std::string::npos);
  EXPECT_EQ(ap_multi_create("/nonexistent.safetensors", nullptr, 2, err, sizeof err), nullptr);
  EXPECT_NE(std::string(err).find("/nonexistent.safetensors"), std::string::npos);
  EXPECT_STREQ(ap_multi_last_error(nullptr), "no ap_multi");
  ap_multi_destroy(m);
  ap_multi_destroy(nullptr);
  for (auto* x : e) ap_engine_destroy(x);
}

}  // namespace
}  // namespace ap
