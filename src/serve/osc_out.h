// serve's output: a body pose as VRChat OSC tracker messages and as VMC protocol messages
// (docs/serve.md, "Output"), built as plain values so tests can read them, and sent with liblo.
//   VRChat: /tracking/trackers/N/position and /rotation ,fff for N = 1..8 (see kVrchatTrackers)
//           plus /tracking/trackers/head/position|rotation; positions in metres, rotations as
//           Unity Euler degrees (x, y, z; applied z, x, y).
//   VMC:    /VMC/Ext/OK ,i 1; /VMC/Ext/T ,f time; /VMC/Ext/Root/Pos ,sfffffff "root" at the
//           origin; /VMC/Ext/Bone/Pos ,sfffffff name px py pz qx qy qz qw for the 22 SMPL joints
//           under Unity HumanBodyBones names (local pose: Hips' position is its world position,
//           every other bone's is its offset from its parent in the parent's frame).
// Both take the output convention (Unity for VRChat and VMC receivers; see coords.h).
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "runtime/coords.h"
#include "runtime/pose_engine.h"

namespace ap::serve {

struct OscMessage {
  std::string address;
  std::string str;  // the leading string argument, when has_str
  bool has_str = false;
  std::vector<int32_t> ints;  // then the ints, then the floats
  std::vector<float> floats;
  std::string Types() const;
};

struct VrchatTracker {
  int number;  // the N of /tracking/trackers/N
  int joint;   // SMPL-22 joint
  const char* what;
};
// 1 hips (pelvis), 2 chest (spine3), 3 left foot (left ankle), 4 right foot, 5 left knee,
// 6 right knee, 7 left elbow, 8 right elbow.
extern const VrchatTracker kVrchatTrackers[8];
// Unity HumanBodyBones name of each SMPL-22 joint.
extern const char* const kVmcBoneNames[22];

// `body` is at the user's size (Calibration::ToUser) in the project frame.
std::vector<OscMessage> VrchatMessages(const BodyPose& body, Coords out, bool with_head = true);
std::vector<OscMessage> VmcMessages(const BodyPose& body, Coords out, double time_s);

// "HOST:PORT" -> host and port; throws ap::Error when malformed.
void ParseHostPort(const std::string& s, std::string* host, int* port);

// Sends messages over UDP with liblo. Bundles group messages (VMC allows them); a bundle is
// cut before it would pass max_bundle_bytes so datagrams stay under a typical MTU.
class OscSender {
 public:
  OscSender(const std::string& host, int port);
  ~OscSender();
  OscSender(const OscSender&) = delete;
  OscSender& operator=(const OscSender&) = delete;
  // Returns the number of messages sent; failures are counted in errors().
  int Send(const std::vector<OscMessage>& messages, bool bundle, int max_bundle_bytes = 1400);
  long errors() const { return errors_; }  // since construction or ClearErrors
  void ClearErrors() { errors_ = 0; }
  const std::string& last_error() const { return last_error_; }
  std::string url() const;

 private:
  void* address_ = nullptr;  // lo_address
  std::string host_;
  int port_;
  long errors_ = 0;
  std::string last_error_;
};

}  // namespace ap::serve
