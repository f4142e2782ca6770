// VRChat OSC tracker and VMC output (see osc_out.h).
#include "serve/osc_out.h"

#include <lo/lo.h>

#include <cstdlib>

#include "core/error.h"
#include "core/skeleton.h"

namespace ap::serve {

const VrchatTracker kVrchatTrackers[8] = {
    {1, smpl::kPelvis, "hips"},          {2, smpl::kSpine3, "chest"},
    {3, smpl::kLeftAnkle, "left foot"},  {4, smpl::kRightAnkle, "right foot"},
    {5, smpl::kLeftKnee, "left knee"},   {6, smpl::kRightKnee, "right knee"},
    {7, smpl::kLeftElbow, "left elbow"}, {8, smpl::kRightElbow, "right elbow"},
};

const char* const kVmcBoneNames[22] = {
    "Hips",         "LeftUpperLeg",  "RightUpperLeg", "Spine",      "LeftLowerLeg", "RightLowerLeg",
    "Chest",        "LeftFoot",      "RightFoot",     "UpperChest", "LeftToes",     "RightToes",
    "Neck",         "LeftShoulder",  "RightShoulder", "Head",       "LeftUpperArm", "RightUpperArm",
    "LeftLowerArm", "RightLowerArm", "LeftHand",      "RightHand",
};

std::string OscMessage::Types() const {
  std::string t = has_str ? "s" : "";
  t.append(ints.size(), 'i');
  t.append(floats.size(), 'f');
  return t;
}

namespace {

OscMessage Floats(const std::string& address, const Vec3& v) {
  OscMessage m;
  m.address = address;
  m.floats = {static_cast<float>(v.x()), static_cast<float>(v.y()), static_cast<float>(v.z())};
  return m;
}

OscMessage PosQuat(const std::string& address, const std::string& name, const Vec3& p,
                   const Quat& q) {
  OscMessage m;
  m.address = address;
  m.str = name;
  m.has_str = true;
  m.floats = {static_cast<float>(p.x()), static_cast<float>(p.y()), static_cast<float>(p.z()),
              static_cast<float>(q.x()), static_cast<float>(q.y()), static_cast<float>(q.z()),
              static_cast<float>(q.w())};
  return m;
}

}  // namespace

std::vector<OscMessage> VrchatMessages(const BodyPose& body, Coords out, bool with_head) {
  std::vector<OscMessage> msgs;
  msgs.reserve(18);
  auto add = [&](const std::string& base, int joint) {
    msgs.push_back(Floats(base + "/position", ConvertPosition(out, body.position[joint])));
    msgs.push_back(
        Floats(base + "/rotation", UnityEulerDegrees(ConvertRotation(out, body.global[joint]))));
  };
  for (const VrchatTracker& t : kVrchatTrackers)
    add("/tracking/trackers/" + std::to_string(t.number), t.joint);
  if (with_head) add("/tracking/trackers/head", smpl::kHead);
  return msgs;
}

std::vector<OscMessage> VmcMessages(const BodyPose& body, Coords out, double time_s) {
  std::vector<OscMessage> msgs;
  msgs.reserve(25);
  OscMessage ok;
  ok.address = "/VMC/Ext/OK";
  ok.ints = {1};
  msgs.push_back(ok);
  OscMessage t;
  t.address = "/VMC/Ext/T";
  t.floats = {static_cast<float>(time_s)};
  msgs.push_back(t);
  msgs.push_back(PosQuat("/VMC/Ext/Root/Pos", "root", Vec3::Zero(), Quat::Identity()));
  const Skeleton& skel = Smpl22();
  for (int j = 0; j < 22; ++j) {
    const int p = skel.parents[j];
    const Vec3 local_pos =
        p < 0 ? body.position[j]
              : Vec3(body.global[p].transpose() * (body.position[j] - body.position[p]));
    const Mat3 local_rot = ConvertRotation(out, body.local[j]);
    msgs.push_back(PosQuat("/VMC/Ext/Bone/Pos", kVmcBoneNames[j], ConvertPosition(out, local_pos),
                           Quat(local_rot).normalized()));
  }
  return msgs;
}

void ParseHostPort(const std::string& s, std::string* host, int* port) {
  const std::size_t colon = s.rfind(':');
  if (colon == std::string::npos || colon == 0 || colon + 1 == s.size())
    throw Error("'" + s + "' is not HOST:PORT");
  const std::string ps = s.substr(colon + 1);
  char* end = nullptr;
  const long p = std::strtol(ps.c_str(), &end, 10);
  if (*end != '\0' || p < 1 || p > 65535) throw Error("'" + s + "': the port must be 1..65535");
  *host = s.substr(0, colon);
  *port = static_cast<int>(p);
}

OscSender::OscSender(const std::string& host, int port) : host_(host), port_(port) {
  address_ = lo_address_new(host.c_str(), std::to_string(port).c_str());
  if (!address_) throw Error("cannot make an OSC address for " + host + ":" + std::to_string(port));
}

OscSender::~OscSender() {
  if (address_) lo_address_free(static_cast<lo_address>(address_));
}

std::string OscSender::url() const { return "osc.udp://" + host_ + ":" + std::to_string(port_); }

int OscSender::Send(const std::vector<OscMessage>& messages, bool bundle, int max_bundle_bytes) {
  lo_address a = static_cast<lo_address>(address_);
  auto make = [](const OscMessage& m) {
    lo_message msg = lo_message_new();
    if (m.has_str) lo_message_add_string(msg, m.str.c_str());
    for (int32_t i : m.ints) lo_message_add_int32(msg, i);
    for (float f : m.floats) lo_message_add_float(msg, f);
    return msg;
  };
  auto fail = [&]() {
    ++errors_;
    const char* e = lo_address_errstr(a);
    last_error_ = e ? e : "unknown error";
  };
  int sent = 0;
  if (!bundle) {
    for (const OscMessage& m : messages) {
      lo_message msg = make(m);
      if (lo_send_message(a, m.address.c_str(), msg) < 0) {
        fail();
      } else {
        ++sent;
      }
      lo_message_free(msg);
    }
    return sent;
  }
  std::size_t k = 0;
  while (k < messages.size()) {
    lo_bundle b = lo_bundle_new(lo_timetag{0U, 1U});  // LO_TT_IMMEDIATE (a C99 literal)
    const std::size_t first = k;
    std::size_t bytes = 16;  // "#bundle\0" and the timetag
    while (k < messages.size()) {
      lo_message msg = make(messages[k]);
      const std::size_t len = 4 + lo_message_length(msg, messages[k].address.c_str());
      if (k > first && bytes + len > static_cast<std::size_t>(max_bundle_bytes)) {
        lo_message_free(msg);
        break;
      }
      lo_bundle_add_message(b, messages[k].address.c_str(), msg);  // the bundle owns it now
      bytes += len;
      ++k;
    }
    if (lo_send_bundle(a, b) < 0) {
      fail();
    } else {
      sent += static_cast<int>(k - first);
    }
    lo_bundle_free_recursive(b);
  }
  return sent;
}

}  // namespace ap::serve
