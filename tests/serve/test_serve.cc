// serve without the tool: coordinate conventions (against interfaces.md's Unity <-> OpenXR
// formula and Unity's Euler semantics), JSON-lines and OSC input parsing, the VRChat and VMC
// messages of a known body, and a liblo loopback round trip through Server.
#include <arpa/inet.h>
#include <gtest/gtest.h>

#include <lo/lo.h>
#include <sys/socket.h>
#include <unistd.h>
#include <fstream>

#include <cmath>
#include <cstdlib>
#include <map>
#include <set>

#include "../file_fixtures.h"
#include "../runtime/network_fixture.h"
#include "core/error.h"
#include "core/skeleton.h"
#include "osc_receiver.h"
#include "runtime/coords.h"
#include "runtime/engine_group.h"
#include "runtime/network_model.h"
#include "runtime/procedural_pose.h"
#include "serve/input.h"
#include "serve/osc_out.h"
#include "serve/server.h"

namespace ap::serve {
namespace {

constexpr int J = smpl::kNumJoints;

Vec3 Forward(const Quat& q) { return q * Vec3(0, 0, 1); }

TEST(Coords, OpenXrIsTheProjectFrameTurnedHalfAboutY) {
  EXPECT_EQ(ConvertPosition(Coords::kOpenXr, Vec3(1, 2, 3)), Vec3(-1, 2, -3));
  // An HMD with identity orientation looks along OpenXR's -Z: the project's +Z.
  EXPECT_TRUE(ConvertRotation(Coords::kOpenXr, Quat::Identity()).isApprox(Quat::Identity()));
  // Turned to look along OpenXR +X (the user's right when facing -Z): the project's -X.
  const Quat right(AxisRotation(1, -kPi / 2));
  ASSERT_LT((right * Vec3(0, 0, -1) - Vec3(1, 0, 0)).norm(), 1e-12);
  EXPECT_LT((Forward(ConvertRotation(Coords::kOpenXr, right)) - Vec3(-1, 0, 0)).norm(), 1e-12);
}

TEST(Coords, UnityIsTheProjectFrameMirroredInX) {
  EXPECT_EQ(ConvertPosition(Coords::kUnity, Vec3(1, 2, 3)), Vec3(-1, 2, 3));
  // Unity Quaternion.Euler(0, 90, 0) = (x 0, y 0.7071, z 0, w 0.7071) looks along Unity +X,
  // the user's right: the project's -X.
  const Quat yaw90(std::sqrt(0.5), 0, std::sqrt(0.5), 0);
  EXPECT_LT((Forward(ConvertRotation(Coords::kUnity, yaw90)) - Vec3(-1, 0, 0)).norm(), 1e-12);
  // Unity -> project -> OpenXR equals interfaces.md's Unity to OpenXR: p (x, y, -z),
  // q (-x, -y, z, w).
  const Quat qu = Quat(0.3, -0.2, 0.5, 0.7).normalized();
  const Quat qx = ConvertRotation(Coords::kOpenXr, ConvertRotation(Coords::kUnity, qu));
  EXPECT_TRUE(qx.isApprox(Quat(qu.w(), -qu.x(), -qu.y(), qu.z())));
  const Vec3 pu(0.4, 1.5, -0.8);
  EXPECT_EQ(ConvertPosition(Coords::kOpenXr, ConvertPosition(Coords::kUnity, pu)),
            Vec3(0.4, 1.5, 0.8));
  // Matrices and quaternions agree.
  EXPECT_TRUE(ConvertRotation(Coords::kUnity, qu.toRotationMatrix())
                  .isApprox(ConvertRotation(Coords::kUnity, qu).toRotationMatrix()));
  EXPECT_THROW(ParseCoords("steamvr"), Error);
  EXPECT_EQ(ParseCoords("unity"), Coords::kUnity);
}

TEST(Coords, UnityEulerAnglesAreZThenXThenYAboutFixedAxes) {
  auto deg = [](double d) { return Deg2Rad(d); };
  // Pitch 90 makes Unity's forward (+Z) point down.
  const Mat3 pitch = AxisRotation(0, deg(90));
  ASSERT_LT((pitch * Vec3(0, 0, 1) - Vec3(0, -1, 0)).norm(), 1e-12);
  EXPECT_LT((UnityEulerDegrees(pitch) - Vec3(90, 0, 0)).norm(), 1e-9);
  EXPECT_LT((UnityEulerDegrees(AxisRotation(1, deg(90))) - Vec3(0, 90, 0)).norm(), 1e-9);
  // R = Ry(30) Rx(20) Rz(10): z first, then x, then y.
  const Mat3 R = AxisRotation(1, deg(30)) * AxisRotation(0, deg(20)) * AxisRotation(2, deg(10));
  EXPECT_LT((UnityEulerDegrees(R) - Vec3(20, 30, 10)).norm(), 1e-9);
  const Mat3 S = AxisRotation(1, deg(-150)) * AxisRotation(0, deg(-40)) * AxisRotation(2, deg(170));
  EXPECT_LT((UnityEulerDegrees(S) - Vec3(-40, -150, 170)).norm(), 1e-9);
  EXPECT_LT(UnityEulerDegrees(Mat3::Identity()).norm(), 1e-12);
}

TEST(Input, JsonLinesV1) {
  const ParsedFrame f = ParseJsonFrame(
      R"({"v":1,"t":1.25,"head":{"p":[0.1,1.7,-0.2],"q":[1,0,0,0]},
          "left":{"p":[-0.3,1.2,-0.4],"q":[0.7071,0,0.7071,0]},"right":null,"extra":7})",
      Coords::kOpenXr);
  EXPECT_TRUE(f.has_time);
  EXPECT_DOUBLE_EQ(f.frame.time, 1.25);
  EXPECT_TRUE(f.frame.trackers[0].valid);
  EXPECT_LT((f.frame.trackers[0].position - Vec3(-0.1, 1.7, 0.2)).norm(), 1e-12);
  EXPECT_LT((f.frame.trackers[1].position - Vec3(0.3, 1.2, 0.4)).norm(), 1e-12);
  EXPECT_TRUE(f.frame.trackers[1].rotation.isApprox(Quat(0.7071, 0, 0.7071, 0)));  // y kept
  EXPECT_FALSE(f.frame.trackers[2].valid);                                         // null: lost
  EXPECT_FALSE(f.frame.trackers[3].valid);                                         // missing: lost
  const ParsedFrame g = ParseJsonFrame(R"({"v":1,"head":null})", Coords::kUnity);
  EXPECT_FALSE(g.has_time);
  const char* bad[] = {
      "",
      "not json",
      R"([1,2,3])",
      R"({"t":1})",
      R"({"v":2,"t":1})",
      R"({"v":"1"})",
      R"({"v":1,"t":"soon"})",
      R"({"v":1,"head":{"p":[0,1],"q":[1,0,0,0]}})",
      R"({"v":1,"head":{"p":[0,1,2],"q":[1,0,0]}})",
      R"({"v":1,"head":{"p":[0,1,"x"],"q":[1,0,0,0]}})",
      R"({"v":1,"head":[0,1,2]})",
      R"({"v":1,"head":{"q":[1,0,0,0]}})",
      R"({"v":1,"t":1e300})",
      R"({"v":1,"t":-2e10})",
      R"({"v":1,"head":{"p":[0,1e30,0],"q":[1,0,0,0]}})",
      R"({"v":1,"head":{"p":[0,1,0],"q":[1e308,0,0,0]}})",
      R"({"v":1,"head":{"p":[0,1,0],"q":[0.1,0,0,0]}})",
  };
  for (const char* b : bad) EXPECT_THROW(ParseJsonFrame(b, Coords::kOpenXr), Error) << b;
}

TEST(Input, OscFramesCollectTrackersUntilClosed) {
  OscFrameAssembler a(Coords::kUnity);
  EXPECT_TRUE(a.Tracker("head", Vec3(0.1, 1.6, 0.2), Quat::Identity()));
  EXPECT_TRUE(a.Tracker("right", Vec3(0.3, 1.1, 0.2), Quat::Identity()));
  EXPECT_TRUE(a.Lost("left"));
  EXPECT_FALSE(a.Tracker("tail", Vec3::Zero(), Quat::Identity()));
  const TrackerFrame f = a.Close(2.0);
  EXPECT_DOUBLE_EQ(f.time, 2.0);
  EXPECT_TRUE(f.trackers[0].valid);
  EXPECT_LT((f.trackers[0].position - Vec3(-0.1, 1.6, 0.2)).norm(), 1e-12);
  EXPECT_FALSE(f.trackers[1].valid);
  EXPECT_TRUE(f.trackers[2].valid);
  EXPECT_FALSE(f.trackers[3].valid);
  const TrackerFrame g = a.Close(2.1);  // nothing sent since: all lost
  for (const TrackerSample& s : g.trackers) EXPECT_FALSE(s.valid);
}

// SMPL's rest body standing at `shift`, at user size `scale`, turned by `yaw` about +Y.
BodyPose RestBody(double yaw = 0) {
  BodyPose b;
  b.local.fill(Mat3::Identity());
  b.local[0] = AxisRotation(1, yaw);
  const Vec3 root(0.5, 1.0, -0.2);
  ForwardKinematics(Smpl22(), b.local.data(), &root, 1, b.global.data(), b.position.data());
  b.root_translation = root;
  return b;
}

TEST(Output, VrchatTrackersOfARestBody) {
  const BodyPose b = RestBody();
  const std::vector<OscMessage> m = VrchatMessages(b, Coords::kUnity);
  ASSERT_EQ(m.size(), 18u);
  std::map<std::string, Vec3> v;
  for (const OscMessage& x : m) {
    EXPECT_EQ(x.Types(), "fff");
    v[x.address] = Vec3(x.floats[0], x.floats[1], x.floats[2]);
  }
  const Vec3 hips = v["/tracking/trackers/1/position"];
  EXPECT_NEAR(hips.x(), -b.position[0].x(), 1e-6);  // Unity's x is mirrored
  EXPECT_NEAR(hips.y(), b.position[0].y(), 1e-6);
  EXPECT_NEAR(hips.z(), b.position[0].z(), 1e-6);
  EXPECT_LT(hips.y(), v["/tracking/trackers/head/position"].y());
  // The left foot (tracker 3) is on the body's left: Unity -X relative to the hips.
  EXPECT_LT(v["/tracking/trackers/3/position"].x(), hips.x());
  EXPECT_GT(v["/tracking/trackers/4/position"].x(), hips.x());
  EXPECT_LT(v["/tracking/trackers/3/position"].y(), v["/tracking/trackers/5/position"].y());
  for (int n = 1; n <= 8; ++n)
    EXPECT_LT(v["/tracking/trackers/" + std::to_string(n) + "/rotation"].norm(), 1e-4) << n;
  // A body turned 90 degrees to its left (towards project +X, Unity -X): yaw -90 in Unity.
  const std::vector<OscMessage> t = VrchatMessages(RestBody(kPi / 2), Coords::kUnity, false);
  ASSERT_EQ(t.size(), 16u);
  EXPECT_EQ(t[1].address, "/tracking/trackers/1/rotation");
  EXPECT_NEAR(t[1].floats[0], 0, 1e-4);
  EXPECT_NEAR(t[1].floats[1], -90, 1e-4);
  EXPECT_NEAR(t[1].floats[2], 0, 1e-4);
}

TEST(Output, VmcBonesOfARestBody) {
  const BodyPose b = RestBody();
  const std::vector<OscMessage> m = VmcMessages(b, Coords::kUnity, 1.5);
  ASSERT_EQ(m.size(), 25u);
  EXPECT_EQ(m[0].address, "/VMC/Ext/OK");
  EXPECT_EQ(m[0].Types(), "i");
  EXPECT_EQ(m[1].address, "/VMC/Ext/T");
  EXPECT_FLOAT_EQ(m[1].floats[0], 1.5f);
  EXPECT_EQ(m[2].address, "/VMC/Ext/Root/Pos");
  EXPECT_EQ(m[2].str, "root");
  std::map<std::string, OscMessage> bones;
  for (std::size_t k = 3; k < m.size(); ++k) {
    EXPECT_EQ(m[k].address, "/VMC/Ext/Bone/Pos");
    EXPECT_EQ(m[k].Types(), "sfffffff");
    bones[m[k].str] = m[k];
  }
  ASSERT_EQ(bones.size(), 22u);
  for (const char* name :
       {"Hips", "Spine", "Chest", "UpperChest", "Neck", "Head", "LeftUpperLeg", "RightLowerLeg",
        "LeftFoot", "RightToes", "LeftShoulder", "RightUpperArm", "LeftLowerArm", "RightHand"})
    EXPECT_EQ(bones.count(name), 1u) << name;
  const OscMessage& hips = bones["Hips"];
  EXPECT_NEAR(hips.floats[0], -b.position[0].x(), 1e-6);
  EXPECT_NEAR(hips.floats[1], b.position[0].y(), 1e-6);
  // LeftUpperLeg: SMPL's left hip offset (0.069520, -0.091406, -0.006815), x mirrored.
  const OscMessage& lul = bones["LeftUpperLeg"];
  EXPECT_NEAR(lul.floats[0], -0.069520, 1e-5);
  EXPECT_NEAR(lul.floats[1], -0.091406, 1e-5);
  EXPECT_NEAR(lul.floats[2], -0.006815, 1e-5);
  EXPECT_NEAR(lul.floats[6], 1.0, 1e-6);  // identity rotation: qw = 1
  // A bent left elbow (about SMPL's +Y) is a rotation about Unity's -Y... mirrored: qy negated.
  BodyPose bent = RestBody();
  bent.local[18] = AxisRotation(1, 0.5);
  ForwardKinematics(Smpl22(), bent.local.data(), &bent.root_translation, 1, bent.global.data(),
                    bent.position.data());
  for (const OscMessage& x : VmcMessages(bent, Coords::kUnity, 0))
    if (x.str == "LeftLowerArm") {
      EXPECT_NEAR(x.floats[4], -std::sin(0.25), 1e-6);  // qy
      EXPECT_NEAR(x.floats[6], std::cos(0.25), 1e-6);   // qw
    }
}

TEST(Output, HostPort) {
  std::string h;
  int p = 0;
  ParseHostPort("127.0.0.1:9000", &h, &p);
  EXPECT_EQ(h, "127.0.0.1");
  EXPECT_EQ(p, 9000);
  for (const char* bad : {"9000", ":9000", "host:", "host:70000", "host:9x"})
    EXPECT_THROW(ParseHostPort(bad, &h, &p), Error) << bad;
}

TEST(Server, LoopbackRoundTripFromJsonAndOsc) {
  Receiver vrchat, vmc;
  ServeOptions o;
  o.json_port = 0;
  o.osc_port = 0;
  o.vrchat = vrchat.hostport();
  o.vmc = vmc.hostport();
  o.max_frames = 8;
  o.duration_s = 5;  // a bound if frames went missing
  o.log_frames = true;
  std::string log;
  o.log = [&log](const std::string& line) { log += line + "\n"; };
  Server server(MakeProceduralEngine(), o);
  ASSERT_GT(server.json_port(), 0);
  ASSERT_GT(server.osc_port(), 0);
  // Datagrams queue on the bound sockets until Run reads them.
  const int fd = socket(AF_INET, SOCK_DGRAM, 0);
  sockaddr_in to{};
  to.sin_family = AF_INET;
  to.sin_port = htons(static_cast<uint16_t>(server.json_port()));
  to.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  std::string two_lines;
  for (int k = 0; k < 4; ++k) {
    char line[512];
    std::snprintf(line, sizeof line,
                  "{\"v\":1,\"t\":%.17g,\"head\":{\"p\":[0,1.6,0],\"q\":[1,0,0,0]},"
                  "\"left\":{\"p\":[-0.6,1.4,-0.1],\"q\":[1,0,0,0]},"
                  "\"right\":{\"p\":[0.6,1.4,-0.1],\"q\":[1,0,0,0]}}\n",
                  k / 60.0);
    if (k < 2) {
      two_lines += line;  // two frames in one datagram
      if (k == 1)
        sendto(fd, two_lines.data(), two_lines.size(), 0, reinterpret_cast<sockaddr*>(&to),
               sizeof to);
    } else {
      sendto(fd, line, std::strlen(line), 0, reinterpret_cast<sockaddr*>(&to), sizeof to);
    }
  }
  const char* junk = "{\"v\":9}";
  sendto(fd, junk, std::strlen(junk), 0, reinterpret_cast<sockaddr*>(&to), sizeof to);
  close(fd);
  lo_address osc = lo_address_new("127.0.0.1", std::to_string(server.osc_port()).c_str());
  for (int k = 4; k < 8; ++k) {
    lo_send(osc, "/avatarposer/tracker", "sfffffff", "head", 0.0f, 1.6f, 0.0f, 1.0f, 0.0f, 0.0f,
            0.0f);
    lo_send(osc, "/avatarposer/tracker", "sfffffff", "left", -0.6f, 1.4f, -0.1f, 1.0f, 0.0f, 0.0f,
            0.0f);
    lo_send(osc, "/avatarposer/tracker", "sfffffff", "right", 0.6f, 1.4f, -0.1f, 1.0f, 0.0f, 0.0f,
            0.0f);
    lo_send(osc, "/avatarposer/frame", "d", k / 60.0);
  }
  lo_send(osc, "/avatarposer/nonsense", "i", 3);
  lo_address_free(osc);
  const ServeStats& st = server.Run();
  SCOPED_TRACE(log);
  EXPECT_EQ(st.engine_dropped, 0);
  EXPECT_EQ(st.json_frames, 4);
  EXPECT_EQ(st.osc_frames, 4);
  EXPECT_GE(st.bad_messages, 1);  // the v:9 line (the OSC nonsense may come after the 8th frame)
  EXPECT_EQ(st.poses_sent, 8);
  EXPECT_EQ(st.latency_us.size(), 8u);
  EXPECT_GT(st.LatencyMean(), 0.0);
  vrchat.Drain();
  vmc.Drain();
  EXPECT_EQ(vrchat.got.size(), 8u * 18u);
  EXPECT_EQ(vmc.got.size(), 8u * 25u);
  double hips_y = 0, head_y = 0;
  for (const Receiver::Msg& m : vrchat.got) {
    EXPECT_EQ(m.types, "fff");
    for (float x : m.f) EXPECT_TRUE(std::isfinite(x));
    if (m.path == "/tracking/trackers/1/position") hips_y = m.f[1];
    if (m.path == "/tracking/trackers/head/position") head_y = m.f[1];
  }
  // The head joint sits 0.07 m below the HMD; the hips well below that.
  EXPECT_NEAR(head_y, 1.53, 1e-4);
  EXPECT_LT(hips_y, head_y - 0.4);
  int bones = 0;
  for (const Receiver::Msg& m : vmc.got)
    if (m.path == "/VMC/Ext/Bone/Pos") ++bones;
  EXPECT_EQ(bones, 8 * J);
}

// The local address of the UDP socket on `port` from /proc/net/udp ("0100007F": 127.0.0.1).
std::string UdpLocalAddress(int port) {
  std::ifstream in("/proc/net/udp");
  std::string line;
  char want[8];
  std::snprintf(want, sizeof want, "%04X", port);
  while (std::getline(in, line)) {
    const auto colon = line.find(':', line.find(':') + 1);
    if (colon != std::string::npos && line.compare(colon + 1, 4, want) == 0)
      return line.substr(colon - 8, 8);
  }
  return "";
}

// Frames no device sends (a time of 1e300 s, a position of 1e30 m, a huge quaternion, bytes that
// are not OSC) are counted as bad messages; a stray frame far in the future restarts the stream
// and the valid frames after it all come through. Both inputs listen on loopback only.
// Both inputs on any free loopback port, no outputs, the log collected in *log.
ServeOptions LoopbackOptions(std::string* log) {
  ServeOptions o;
  o.json_port = 0;
  o.osc_port = 0;
  o.vrchat.clear();
  o.vmc.clear();
  o.log = [log](const std::string& line) { *log += line + "\n"; };
  return o;
}

TEST(Server, AbsurdFramesAreCountedAndLaterFramesStillArrive) {
  std::string log;
  ServeOptions o = LoopbackOptions(&log);
  o.duration_s = 1;  // reads everything queued
  Server server(MakeProceduralEngine(), o);
  EXPECT_EQ(UdpLocalAddress(server.json_port()), "0100007F");
  EXPECT_EQ(UdpLocalAddress(server.osc_port()), "0100007F");
  const int fd = socket(AF_INET, SOCK_DGRAM, 0);
  sockaddr_in to{};
  to.sin_family = AF_INET;
  to.sin_port = htons(static_cast<uint16_t>(server.json_port()));
  to.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  const auto send = [&](const std::string& line) {
    sendto(fd, line.data(), line.size(), 0, reinterpret_cast<sockaddr*>(&to), sizeof to);
  };
  const auto frame = [](double t, const char* head_p = "[0,1.6,0]") {
    char line[512];
    std::snprintf(line, sizeof line,
                  "{\"v\":1,\"t\":%.17g,\"head\":{\"p\":%s,\"q\":[1,0,0,0]},"
                  "\"left\":{\"p\":[-0.6,1.4,-0.1],\"q\":[1,0,0,0]},"
                  "\"right\":{\"p\":[0.6,1.4,-0.1],\"q\":[1,0,0,0]}}",
                  t, head_p);
    return std::string(line);
  };
  send(frame(1e300));
  send(frame(1.0, "[0,1e30,0]"));
  send(frame(1e9));  // within range: a clock jump, the stream restarts
  for (int k = 0; k < 6; ++k) send(frame(1.0 + k / 60.0));
  close(fd);
  lo_address osc = lo_address_new("127.0.0.1", std::to_string(server.osc_port()).c_str());
  lo_send(osc, "/avatarposer/frame", "d", 1e300);
  lo_send(osc, "/avatarposer/tracker", "sfffffff", "head", 0.0f, 3e38f, 0.0f, 1.0f, 0.0f, 0.0f,
          0.0f);
  lo_address_free(osc);
  const int raw = socket(AF_INET, SOCK_DGRAM, 0);
  to.sin_port = htons(static_cast<uint16_t>(server.osc_port()));
  const char garbage[] = "\x01\x02garbage that is not OSC";
  sendto(raw, garbage, sizeof garbage, 0, reinterpret_cast<sockaddr*>(&to), sizeof to);
  close(raw);
  const ServeStats& st = server.Run();
  SCOPED_TRACE(log);
  EXPECT_EQ(st.json_frames, 7);
  EXPECT_EQ(st.poses_sent, 7);
  EXPECT_EQ(st.engine_dropped, 0);
  EXPECT_EQ(st.bad_messages, 5);  // 2 JSON lines, 2 OSC messages, 1 packet that is not OSC
  EXPECT_NE(log.find("dropped for their time"), std::string::npos);
}

// Binary garbage is logged quoted, control bytes escaped (the log once held raw bytes that
// were not even UTF-8), and each datagram path counts what it cannot use.
TEST(Server, GarbageIsLoggedEscapedAndCounted) {
  std::string log;
  Server server(MakeProceduralEngine(), LoopbackOptions(&log));
  const std::string json = std::string("{\"v\":1,\"t\":\x1b[2J\x9c\xff}\n\x01\x02", 21);
  server.HandleJsonDatagram(json.data(), json.size(), Server::Clock::now());
  char garbage[] = "\x9c\xff\x01not OSC at all";
  server.HandleOscDatagram(garbage, sizeof garbage);
  char odd_path[8] = {'/', '\x9c', '\xff', '\0', ',', '\0', '\0', '\0'};  // a valid OSC message
  server.HandleOscDatagram(odd_path, sizeof odd_path);
  EXPECT_EQ(server.stats().bad_messages, 4);  // two JSON lines, two OSC packets
  for (char raw : {'\x1b', '\x9c', '\xff', '\x01'})
    EXPECT_EQ(log.find(raw), std::string::npos) << log;
  EXPECT_NE(log.find("OSC /\\x9c\\xff ,"), std::string::npos) << log;
}

TEST(Server, TPoseCaptureSetsTheUsersSize) {
  ServeOptions o;
  o.json_port = 0;
  o.osc_port = -1;
  o.vrchat = o.vmc = "";
  o.tpose_s = 0.09;
  std::string log;
  o.log = [&log](const std::string& line) { log += line + "\n"; };
  Server server(MakeProceduralEngine(), o);
  // SMPL T-pose scaled by 1.1, feet on the floor, as device poses (default offsets undone).
  const std::vector<Vec3> rest = Smpl22().RestPositions();
  const double feet = std::min(rest[10].y(), rest[11].y());
  const Calibration defaults;
  const int joints[3] = {15, 20, 21};
  int sent = 0;
  for (int k = 0; k < 12; ++k) {
    TrackerFrame f;
    f.time = k / 60.0;
    for (int i = 0; i < 3; ++i) {
      const Vec3 j = (rest[joints[i]] - Vec3(0, feet, 0)) * 1.1;
      f.trackers[i].rotation = defaults.devices[i].rotation.conjugate();
      f.trackers[i].position = j - defaults.devices[i].offset;
    }
    sent += server.HandleFrame(f, true, Server::Clock::now(), "json");
  }
  SCOPED_TRACE(log);
  EXPECT_NEAR(server.engine()->calibration()->BodyScale(), 1.1, 1e-9);
  EXPECT_NEAR(server.engine()->calibration()->ArmFactor(), 1.0, 1e-6);
  EXPECT_NE(log.find("serve: user (unnamed): T-pose calibration from 6 frames"), std::string::npos);
  EXPECT_EQ(sent, 6);  // the frames after the capture (t = 6/60 .. 11/60) make poses
}

// A JSON frame of `user` (no "user" key when empty), standing at x, at time t.
std::string UserLine(const std::string& user, double x, double t) {
  char line[600];
  std::snprintf(line, sizeof line,
                "{\"v\":1,%s\"t\":%.17g,\"head\":{\"p\":[%g,1.6,0],\"q\":[1,0,0,0]},"
                "\"left\":{\"p\":[%g,1.4,-0.1],\"q\":[1,0,0,0]},"
                "\"right\":{\"p\":[%g,1.4,-0.1],\"q\":[1,0,0,0]}}\n",
                user.empty() ? "" : ("\"user\":\"" + user + "\",").c_str(), t, x, x - 0.6, x + 0.6);
  return line;
}

sockaddr_in Address(const char* ip) {
  sockaddr_in a{};
  a.sin_family = AF_INET;
  inet_pton(AF_INET, ip, &a.sin_addr);
  a.sin_port = htons(5555);
  return a;
}

// Several users on one network: the frames of one datagram run as one batch and each user gets
// the body an engine of its own gives; bodies go back to each user's address ("sender"); a user
// beyond --max-users is refused, one who goes quiet leaves and frees its place; OSC names users.
TEST(Server, SeveralUsersEachGetTheirOwnBodyBatched) {
  NetworkConfig c = TinyConfig(Variant::kStreaming);
  c.window = 8;
  const std::string path = test::ScratchDir() / "ap_serve_users.safetensors";
  WriteTensors(path, RandomTensors(c, 7), ConfigJson(c));
  const PoseNetwork net = PoseNetwork::Load(path);
  EngineOptions eo;
  eo.calibration = Calibration{};
  Receiver vmc;
  std::string log;
  ServeOptions o = LoopbackOptions(&log);
  o.vmc = "sender:" + std::to_string(lo_server_get_port(vmc.server));
  o.user_timeout_s = 5;
  Server server(std::make_unique<EngineGroup>(net, 3, eo), o);
  auto alone_a = std::make_unique<PoseEngine>(std::make_unique<NetworkFrameModel>(net), eo);
  auto alone_b = std::make_unique<PoseEngine>(std::make_unique<NetworkFrameModel>(net), eo);
  const sockaddr_in from_a = Address("127.0.0.1"), from_b = Address("127.0.0.2");
  const auto t0 = Server::Clock::now();
  for (int k = 0; k < 20; ++k) {
    const double t = k / 60.0;
    const std::string a = UserLine("alice", 0.0, t), b = UserLine("bob", 2.0, t);
    // alice's datagram also carries an unnamed user's frame: three users in one batch.
    const std::string both = a + UserLine("", -2.0, t);
    server.HandleJsonDatagram(both.data(), both.size(), t0, &from_a);
    server.HandleJsonDatagram(b.data(), b.size(), t0, &from_b);
    alone_a->Push(ParseJsonFrame(a, Coords::kOpenXr).frame);
    alone_b->Push(ParseJsonFrame(b, Coords::kOpenXr).frame);
    while (lo_server_recv_noblock(vmc.server, 0) > 0) {  // keep the socket's buffer from filling
    }
  }
  SCOPED_TRACE(log);
  ASSERT_EQ(server.num_users(), 3);
  ASSERT_NE(server.engine("alice"), nullptr);
  ASSERT_EQ(server.engine("carol"), nullptr);
  for (int j = 0; j < J; ++j) {
    EXPECT_EQ(server.engine("alice")->pose().position[j], alone_a->pose().position[j]) << j;
    EXPECT_EQ(server.engine("bob")->pose().position[j], alone_b->pose().position[j]) << j;
  }
  EXPECT_GT(std::abs(server.engine("bob")->pose().position[0].x() -
                     server.engine("alice")->pose().position[0].x()),
            1.5);
  EXPECT_EQ(server.stats().poses_sent, 60);
  EXPECT_EQ(server.stats().users_joined, 3);
  EXPECT_NE(log.find("user 'alice' joined from 127.0.0.1:5555 (1 of 3)"), std::string::npos);
  // VMC went back to each sender: alice's and bob's bodies (both reach this loopback receiver),
  // the unnamed user's too (it came from alice's address).
  vmc.Drain();
  int hips = 0;
  std::set<int> xs;
  for (const Receiver::Msg& m : vmc.got)
    if (m.path == "/VMC/Ext/Bone/Pos" && m.str == "Hips") {
      ++hips;
      xs.insert(static_cast<int>(std::lround(-m.f[0])));  // Unity x is the project's -x
    }
  EXPECT_EQ(hips, 60);
  EXPECT_EQ(xs, (std::set<int>{-2, 0, 2}));

  // A fourth user finds every place taken.
  const std::string d = UserLine("dave", 4.0, 1.0);
  server.HandleJsonDatagram(d.data(), d.size(), t0, &from_b);
  EXPECT_EQ(server.stats().frames_refused, 1);
  EXPECT_NE(log.find("user 'dave' refused: all 3 places are taken"), std::string::npos);
  // Six seconds later the others have gone quiet: they leave, dave joins.
  server.HandleJsonDatagram(d.data(), d.size(), t0 + std::chrono::seconds(6), &from_b);
  EXPECT_EQ(server.num_users(), 1);
  EXPECT_EQ(server.stats().users_left, 3);
  EXPECT_NE(log.find("user 'bob' left (no frames for 5 s)"), std::string::npos);
  // OSC: the user's name first.
  lo_bundle bundle = lo_bundle_new(LO_TT_IMMEDIATE);
  const char* names[3] = {"head", "left", "right"};
  const float xs_osc[3] = {0.0f, -0.6f, 0.6f};
  for (int i = 0; i < 3; ++i) {
    lo_message m = lo_message_new();
    lo_message_add(m, "ssfffffff", "erin", names[i], xs_osc[i], 1.5f, 0.0f, 1.0f, 0.0f, 0.0f, 0.0f);
    lo_bundle_add_message(bundle, "/avatarposer/tracker", m);
  }
  lo_message f = lo_message_new();
  lo_message_add(f, "sd", "erin", 0.5);
  lo_bundle_add_message(bundle, "/avatarposer/frame", f);
  std::size_t size = 0;
  void* bytes = lo_bundle_serialise(bundle, nullptr, &size);
  server.HandleOscDatagram(static_cast<char*>(bytes), size, &from_a);
  std::free(bytes);
  lo_bundle_free_recursive(bundle);
  ASSERT_NE(server.engine("erin"), nullptr);
  EXPECT_TRUE(server.engine("erin")->has_pose());
  EXPECT_TRUE(server.engine("erin")->pose().tracking);
  // Bad names are bad messages.
  const std::string bad = "{\"v\":1,\"user\":\"\\u0007\",\"head\":null}\n{\"v\":1,\"user\":3}\n";
  const long before = server.stats().bad_messages;
  server.HandleJsonDatagram(bad.data(), bad.size(), t0);
  EXPECT_EQ(server.stats().bad_messages, before + 2);
}

TEST(Server, APortInUseIsAnError) {
  ServeOptions o;
  o.json_port = 0;
  o.osc_port = -1;
  o.log = [](const std::string&) {};
  Server a(MakeProceduralEngine(), o);
  o.json_port = a.json_port();
  EXPECT_THROW(Server(MakeProceduralEngine(), o), Error);
  o.json_port = 0;
  o.vrchat = "nohostport";
  EXPECT_THROW(Server(MakeProceduralEngine(), o), Error);
}

}  // namespace
}  // namespace ap::serve
