// serve's input messages, independent of sockets (docs/serve.md, "Input"):
//   JSON lines, protocol v1: one object per line (a datagram may hold several lines)
//     {"v":1,"t":12.345,"head":{"p":[x,y,z],"q":[w,x,y,z]},"left":{...},"right":{...},
//      "pelvis":{...}}
//     "t" (seconds, increasing) is optional: without it the receive time is used; a tracker
//     that is missing or null is lost for that frame; "user" (optional) names whose trackers
//     they are, for a server animating several people; "key" the shared key (access.h); unknown
//     keys are ignored.
//   OSC: /avatarposer/tracker ,sfffffff name px py pz qw qx qy qz  (name head|left|right|pelvis)
//        /avatarposer/lost ,s name
//        /avatarposer/frame ,d t  (or ,f t, or no argument: the receive time) closes the frame;
//        a tracker not sent since the previous frame is lost in it.
//        Each also with the user first: ,ssfffffff user name ..., ,ss user name, ,sd user t, ,s
//        user.
//        /avatarposer/key ,s key: the shared key of the messages after it in the same packet.
// Poses are device poses in the input's coordinate convention; parsing converts them to the
// project frame (coords.h). Calibration runs after this.
#pragma once

#include <array>
#include <string>

#include "runtime/coords.h"
#include "runtime/pose_engine.h"

namespace ap::serve {

// Tracker index in TrackerFrame order from its name: head 0, left 1, right 2, pelvis 3; -1
// for anything else.
int TrackerIndex(const std::string& name);
extern const char* const kTrackerNames[4];

struct ParsedFrame {
  TrackerFrame frame;     // device poses in the project frame; lost trackers have valid false
  bool has_time = false;  // false: frame.time is unset, the caller uses the receive time
  std::string user;       // "" when the frame names none
  bool has_key = false;   // "key": the shared key it carries (access.h)
  std::string key;
};

// A user name as input may give it: 1 to 64 printable ASCII characters. Returns what is wrong,
// or "" when nothing.
std::string CheckUser(const std::string& user);

// One JSON line -> a frame. Throws ap::Error saying what is wrong (never crashes on input).
ParsedFrame ParseJsonFrame(const std::string& line, Coords coords);

// What a device can plausibly send: positions within kMaxTrackerDistance (pose_engine.h) metres,
// quaternions of length 0 (a lost sample) or within [0.5, 2] (the engine renormalises those),
// frame times within +-kMaxEngineTime seconds. Each returns what is wrong, or "" when nothing.
std::string CheckSample(const std::string& name, const Vec3& position, const Quat& rotation);
std::string CheckTime(double t);

// Collects OSC tracker messages until a frame message closes the frame.
class OscFrameAssembler {
 public:
  explicit OscFrameAssembler(Coords coords) : coords_(coords) { Clear(); }
  // Returns false for an unknown tracker name.
  bool Tracker(const std::string& name, const Vec3& p, const Quat& q_wxyz);
  bool Lost(const std::string& name);
  // Closes the frame at time t and starts the next (every tracker lost until sent again).
  TrackerFrame Close(double t);
  int pending() const { return pending_; }

 private:
  void Clear();
  Coords coords_;
  TrackerFrame frame_;
  int pending_ = 0;
};

}  // namespace ap::serve
