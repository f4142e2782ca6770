// `avatarposer inspect`: prints a motion file's skeleton (joint tree with channels and offsets),
// frame count, frame rate and duration, as text or JSON, for BVH and AMASS .npz files.
//   avatarposer inspect FILE [--json] [--fps F]
#include <cstdio>
#include <iostream>
#include <memory>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "command.h"
#include "core/error.h"
#include "io/amass.h"
#include "io/bvh.h"
#include "io/export.h"

namespace ap::tool {
namespace {

struct Args {
  std::string file;
  bool json = false;
  double fps = 0;
};

// What inspect reports, whatever the format.
struct Report {
  std::string format;  // "bvh" or "amass-npz"
  Motion motion;
  std::vector<BvhJoint> joints;  // BVH only (channels, End Sites)
  double header_fps = 0;         // the file's own rate (BVH: 1 / Frame Time; AMASS: source)
  double header_frame_time = 0;  // BVH only
  std::vector<double> betas;     // AMASS only
  std::string gender;            // AMASS only
  int num_channels = 0;          // BVH only: values per frame line
  BvhUnit unit{"m", 1.0};        // BVH only: the length unit its size suggests (GuessBvhUnit)
  double rest_size = 0;          // BVH only: the rest body's extent, file units
};

std::string Num(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.6g", v == 0 ? 0.0 : v);
  return buf;
}

std::string Vec(const Vec3& v) { return Num(v.x()) + " " + Num(v.y()) + " " + Num(v.z()); }

Report Load(const Args& a) {
  Report r;
  if (FileExtension(a.file) == ".npz") {
    AmassSequence seq = LoadAmass(a.file);
    r.format = "amass-npz";
    r.motion = std::move(seq.motion);
    r.header_fps = seq.source_fps;
    r.betas = std::move(seq.betas);
    r.gender = std::move(seq.gender);
  } else {
    BvhFile b = ReadBvh(a.file);
    r.format = "bvh";
    r.num_channels = b.num_channels();
    r.unit = GuessBvhUnit(b);
    r.rest_size = BvhRestExtent(b);
    r.motion = std::move(b.motion);
    r.joints = std::move(b.joints);
    r.header_fps = r.motion.fps;
    r.header_frame_time = b.header_frame_time;
  }
  if (a.fps > 0) r.motion.fps = a.fps;
  return r;
}

int Depth(const Skeleton& s, int j) {
  int d = 0;
  for (int p = s.parents[j]; p >= 0; p = s.parents[p]) ++d;
  return d;
}

std::vector<std::string> ChannelNames(const Report& r, int j) {
  std::vector<std::string> out;
  if (j < static_cast<int>(r.joints.size()))
    for (BvhChannel c : r.joints[j].channels) out.push_back(BvhChannelName(c));
  return out;
}

void PrintJson(const Args& a, const Report& r) {
  const Skeleton& s = r.motion.skeleton;
  nlohmann::ordered_json j;
  j["file"] = a.file;
  j["format"] = r.format;
  j["num_frames"] = r.motion.num_frames;
  j["fps"] = r.motion.fps;
  j["header_fps"] = r.header_fps;
  if (r.format == "bvh") j["header_frame_time"] = r.header_frame_time;
  j["fps_overridden"] = a.fps > 0;
  j["duration"] = r.motion.duration();
  j["num_joints"] = s.size();
  if (r.format == "bvh") {
    j["num_channels"] = r.num_channels;
    j["unit_guess"] = r.unit.name;
    j["metres_per_unit"] = r.unit.metres;
    j["rest_size"] = r.rest_size;
  }
  if (r.format == "amass-npz") {
    j["gender"] = r.gender;
    j["betas"] = r.betas;
  }
  nlohmann::ordered_json joints = nlohmann::ordered_json::array();
  for (int k = 0; k < s.size(); ++k) {
    nlohmann::ordered_json jj;
    jj["name"] = s.names[k];
    jj["index"] = k;
    jj["parent"] = s.parents[k] < 0 ? nlohmann::ordered_json(nullptr)
                                    : nlohmann::ordered_json(s.names[s.parents[k]]);
    jj["parent_index"] = s.parents[k];
    jj["depth"] = Depth(s, k);
    jj["offset"] = {s.offsets[k].x(), s.offsets[k].y(), s.offsets[k].z()};
    if (r.format == "bvh") {
      jj["channels"] = ChannelNames(r, k);
      const BvhJoint& bj = r.joints[k];
      jj["end_site"] =
          bj.has_end_site
              ? nlohmann::ordered_json::array({bj.end_site.x(), bj.end_site.y(), bj.end_site.z()})
              : nlohmann::ordered_json(nullptr);
    }
    joints.push_back(std::move(jj));
  }
  j["joints"] = std::move(joints);
  std::cout << j.dump(2) << "\n";
}

void PrintText(const Args& a, const Report& r) {
  const Skeleton& s = r.motion.skeleton;
  std::ostringstream o;
  o << a.file << ": " << (r.format == "bvh" ? "BVH" : "AMASS npz") << ", " << s.size() << " joints";
  if (r.format == "bvh") o << ", " << r.num_channels << " channels per frame";
  o << "\n";
  o << "frames:     " << r.motion.num_frames << "\n";
  o << "frame rate: " << Num(r.motion.fps) << " Hz";
  if (a.fps > 0) {
    o << " (--fps; the file says " << Num(r.header_fps) << " Hz)";
  } else if (r.format == "bvh") {
    o << " (Frame Time " << Num(r.header_frame_time) << " s)";
  }
  o << "\n";
  o << "duration:   " << Num(r.motion.duration()) << " s\n";
  if (r.format == "bvh")
    o << "size:       " << Num(r.rest_size) << " units at rest; unit " << r.unit.name << " ("
      << Num(r.unit.metres) << " m) makes it " << Num(r.rest_size * r.unit.metres) << " m\n";
  if (r.format == "amass-npz") {
    o << "gender:     " << (r.gender.empty() ? "(none)" : r.gender) << "\n";
    o << "betas:      " << r.betas.size() << "\n";
  }
  o << "skeleton:\n";
  // Depth-first, children in index order (BVH files already are; SMPL-22 is not).
  std::vector<std::vector<int>> children(s.size());
  for (int k = 1; k < s.size(); ++k) children[s.parents[k]].push_back(k);
  std::vector<int> order, stack = {0};
  while (!stack.empty()) {
    const int k = stack.back();
    stack.pop_back();
    order.push_back(k);
    for (auto c = children[k].rbegin(); c != children[k].rend(); ++c) stack.push_back(*c);
  }
  for (int k : order) {
    const std::string ind(2 * (Depth(s, k) + 1), ' ');
    o << ind << s.names[k];
    if (r.format == "bvh") {
      const std::vector<std::string> ch = ChannelNames(r, k);
      o << "  [" << ch.size() << ":";
      for (const std::string& c : ch) o << " " << c;
      o << "]";
    }
    o << "  offset " << Vec(s.offsets[k]) << "\n";
    if (k < static_cast<int>(r.joints.size()) && r.joints[k].has_end_site)
      o << ind << "  End Site  offset " << Vec(r.joints[k].end_site) << "\n";
  }
  std::cout << o.str();
}

int Run(const Args& a) {
  const Report r = Load(a);
  if (a.json) {
    PrintJson(a, r);
  } else {
    PrintText(a, r);
  }
  return 0;
}

Registration reg("inspect", "Print a motion file's skeleton, frame count, frame rate and duration",
                 [](CLI::App& app) {
                   auto a = std::make_shared<Args>();
                   app.add_option("file", a->file, "A .bvh file (or an AMASS .npz)")->required();
                   app.add_flag("--json", a->json, "Print JSON instead of text");
                   app.add_option("--fps", a->fps,
                                  "Frame rate to use instead of the file's (e.g. 60 for the CMU "
                                  "salsa takes, whose header says 120)")
                       ->check(ap::tool::FiniteRange(0.001, 100000.0));
                   app.footer(
                       "Prints the joint tree (indented, with each joint's channels and "
                       "offset, and End Sites), the frame count, frame rate and duration.\n\n"
                       "Examples:\n"
                       "  avatarposer inspect data/mocap/cmu-subset/salsa/01.bvh --fps 60\n"
                       "  avatarposer inspect take.bvh --json | jq '.num_frames, .joints[].name'");
                   return [a] { return Run(*a); };
                 });

}  // namespace
}  // namespace ap::tool
