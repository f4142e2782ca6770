// serve's input messages (see input.h).
#include "serve/input.h"

#include <cstdio>

#include <cmath>
#include <nlohmann/json.hpp>

#include "core/error.h"

namespace ap::serve {

const char* const kTrackerNames[4] = {"head", "left", "right", "pelvis"};

int TrackerIndex(const std::string& name) {
  for (int i = 0; i < 4; ++i)
    if (name == kTrackerNames[i]) return i;
  return -1;
}

namespace {

using nlohmann::json;

double Finite(const json& j, const std::string& what) {
  if (!j.is_number()) throw Error(what + " must be a number");
  const double v = j.get<double>();
  if (!std::isfinite(v)) throw Error(what + " is not finite");
  return v;
}

TrackerSample Sample(const json& j, const std::string& name, Coords coords) {
  TrackerSample s;
  if (j.is_null()) {
    s.valid = false;
    return s;
  }
  if (!j.is_object()) throw Error("\"" + name + "\" must be an object {\"p\":..,\"q\":..} or null");
  auto it_p = j.find("p"), it_q = j.find("q");
  if (it_p == j.end() || !it_p->is_array() || it_p->size() != 3)
    throw Error("\"" + name + ".p\" must be [x, y, z]");
  if (it_q == j.end() || !it_q->is_array() || it_q->size() != 4)
    throw Error("\"" + name + ".q\" must be [w, x, y, z]");
  const json& p = *it_p;
  const json& q = *it_q;
  const std::string wp = "\"" + name + ".p\"", wq = "\"" + name + ".q\"";
  const Vec3 pos(Finite(p[0], wp), Finite(p[1], wp), Finite(p[2], wp));
  const Quat rot(Finite(q[0], wq), Finite(q[1], wq), Finite(q[2], wq), Finite(q[3], wq));
  // A zero quaternion is kept: the engine counts it as a lost sample.
  if (const std::string bad = CheckSample(name, pos, rot); !bad.empty()) throw Error(bad);
  s.position = ConvertPosition(coords, pos);
  s.rotation = ConvertRotation(coords, rot);
  return s;
}

}  // namespace

namespace {
std::string Short(double v) {
  char b[32];
  std::snprintf(b, sizeof b, "%.6g", v);
  return b;
}
}  // namespace

std::string CheckSample(const std::string& name, const Vec3& p, const Quat& q) {
  if (!p.allFinite() || p.cwiseAbs().maxCoeff() > kMaxTrackerDistance)
    return "\"" + name + ".p\" lies beyond " + Short(kMaxTrackerDistance) +
           " m of the origin (or is not finite)";
  const double n = q.coeffs().norm();
  if (!std::isfinite(n) || (n != 0 && (n < 0.5 || n > 2)))
    return "\"" + name + ".q\" has length " + Short(n) +
           ": not a rotation (0 marks a lost sample; lengths 0.5-2 are renormalised)";
  return "";
}

std::string CheckUser(const std::string& user) {
  bool printable = !user.empty() && user.size() <= 64;
  for (const char c : user) printable = printable && c >= 0x20 && c <= 0x7e;
  return printable ? "" : "a user name must be 1 to 64 printable ASCII characters";
}

std::string CheckTime(double t) {
  if (!std::isfinite(t) || std::abs(t) > kMaxEngineTime)
    return "the time " + Short(t) + " s is not finite or beyond +-1e10 s";
  return "";
}

ParsedFrame ParseJsonFrame(const std::string& line, Coords coords) {
  json j;
  try {
    j = json::parse(line);
  } catch (const json::exception& e) {
    throw Error(std::string("not JSON: ") + e.what());
  }
  if (!j.is_object()) throw Error("a frame must be a JSON object");
  auto v = j.find("v");
  if (v == j.end()) throw Error("no protocol version \"v\" (this server speaks \"v\":1)");
  if (!v->is_number_integer() || v->get<long>() != 1)
    throw Error("protocol version " + v->dump() + " unknown (this server speaks \"v\":1)");
  ParsedFrame out;
  if (auto t = j.find("t"); t != j.end() && !t->is_null()) {
    out.frame.time = Finite(*t, "\"t\"");
    if (const std::string bad = CheckTime(out.frame.time); !bad.empty())
      throw Error("\"t\": " + bad);
    out.has_time = true;
  }
  if (auto u = j.find("user"); u != j.end()) {
    if (!u->is_string()) throw Error("\"user\" must be a string");
    out.user = u->get<std::string>();
    if (const std::string bad = CheckUser(out.user); !bad.empty()) throw Error("\"user\": " + bad);
  }
  if (auto k = j.find("key"); k != j.end()) {
    if (!k->is_string() || k->get_ref<const std::string&>().size() > 256)
      throw Error("\"key\" must be a string of at most 256 bytes");
    out.key = k->get<std::string>();
    out.has_key = true;
  }
  for (int i = 0; i < 4; ++i) {
    auto it = j.find(kTrackerNames[i]);
    if (it == j.end()) {
      out.frame.trackers[i].valid = false;
    } else {
      out.frame.trackers[i] = Sample(*it, kTrackerNames[i], coords);
    }
  }
  return out;
}

void OscFrameAssembler::Clear() {
  for (TrackerSample& s : frame_.trackers) s = TrackerSample{Vec3::Zero(), Quat::Identity(), false};
  pending_ = 0;
}

bool OscFrameAssembler::Tracker(const std::string& name, const Vec3& p, const Quat& q) {
  const int i = TrackerIndex(name);
  if (i < 0) return false;
  TrackerSample& s = frame_.trackers[i];
  s.position = ConvertPosition(coords_, p);
  s.rotation = ConvertRotation(coords_, q);
  s.valid = true;  // non-finite values are the engine's to reject
  ++pending_;
  return true;
}

bool OscFrameAssembler::Lost(const std::string& name) {
  const int i = TrackerIndex(name);
  if (i < 0) return false;
  frame_.trackers[i].valid = false;
  ++pending_;
  return true;
}

TrackerFrame OscFrameAssembler::Close(double t) {
  TrackerFrame f = frame_;
  f.time = t;
  Clear();
  return f;
}

}  // namespace ap::serve
