// `avatarposer render`: draws BVH frames (or the SMPL-22 rest pose) to a PNG with the software
// renderer of viz/render.h: front, side and top views, one row per frame.
//   avatarposer render IN.bvh OUT.png [--frames 0,60,120] [--scale S] [--views front,side,top]
//   avatarposer render --rest OUT.png
#include <cmath>
#include <iostream>
#include <string>
#include <vector>

#include "command.h"
#include "core/error.h"
#include "core/skeleton.h"
#include "io/bvh.h"
#include "viz/render.h"

namespace ap::tool {
namespace {

// Units a BVH file may be in, metres per unit. "cmu-asf" is the cgspeed CMU conversion's unit
// (the ASF length unit: 1/0.45 inch).
struct Unit {
  const char* name;
  double metres;
};
constexpr Unit kUnits[] = {
    {"m", 1.0}, {"cm", 0.01}, {"mm", 0.001}, {"inch", 0.0254}, {"cmu-asf", 0.0254 / 0.45}};

// A "reference" root: joint 0 with exactly one child, as game rigs put a root on the floor
// (Bandai's joint_Root) under the hips. Its bone says nothing about the body and is not drawn.
bool HasReferenceRoot(const Skeleton& s) {
  if (s.size() < 3) return false;
  int children = 0;
  for (int j = 1; j < s.size(); ++j) children += s.parents[j] == 0 ? 1 : 0;
  return children == 1;
}

// Size of the rest body in file units: the largest extent of its bounding box (height for an
// A- or I-pose, arm span for a T-pose; both about a body height), a reference root left out.
double RestExtent(const BvhFile& bvh) {
  Skeleton s = bvh.motion.skeleton;
  const bool ref_root = HasReferenceRoot(s);
  if (ref_root)
    for (int j = 1; j < s.size(); ++j)
      if (s.parents[j] == 0) s.offsets[j].setZero();
  std::vector<Vec3> rest = s.RestPositions();
  std::vector<Vec3> pts;
  for (int j = ref_root ? 1 : 0; j < s.size(); ++j) {
    pts.push_back(rest[j]);
    if (j < static_cast<int>(bvh.joints.size()) && bvh.joints[j].has_end_site)
      pts.push_back(rest[j] + bvh.joints[j].end_site);
  }
  Vec3 lo = pts.empty() ? Vec3::Zero() : pts[0], hi = lo;
  for (const Vec3& p : pts) {
    lo = lo.cwiseMin(p);
    hi = hi.cwiseMax(p);
  }
  return (hi - lo).maxCoeff();
}

// Drops joint 0 (re-indexing parents), for a reference root.
RenderSkeleton DropRoot(const RenderSkeleton& in) {
  RenderSkeleton r = in;
  r.positions.erase(r.positions.begin());
  r.side.erase(r.side.begin());
  r.parents.clear();
  for (std::size_t j = 1; j < in.parents.size(); ++j)
    r.parents.push_back(in.parents[j] <= 0 ? -1 : in.parents[j] - 1);
  if (!r.joint_colors.empty()) r.joint_colors.erase(r.joint_colors.begin());
  return r;
}

// The unit that makes the skeleton closest to 1.7 m (in log scale).
Unit GuessUnit(double extent) {
  Unit best = kUnits[0];
  double best_err = 1e300;
  for (const Unit& u : kUnits) {
    const double err = std::abs(std::log(std::max(extent, 1e-9) * u.metres / 1.7));
    if (err < best_err) {
      best_err = err;
      best = u;
    }
  }
  return best;
}

// One frame's joints plus End Sites (as extra leaf joints), metres.
RenderSkeleton FrameSkeleton(const BvhFile& bvh, std::size_t frame, double scale, Rgb color) {
  const Motion& m = bvh.motion;
  const int J = m.num_joints();
  RenderSkeleton r = RenderSkeletonFromMotion(m, frame, color, scale);
  std::vector<Mat3> grot(J);
  std::vector<Vec3> gpos(J);
  ForwardKinematicsWithTranslations(m.skeleton, m.rotations.data() + frame * J,
                                    m.translations.data() + frame * J, 1, grot.data(), gpos.data());
  if (bvh.joints.size() != static_cast<std::size_t>(J)) return r;
  for (int j = 0; j < J; ++j) {
    if (!bvh.joints[j].has_end_site) continue;
    r.positions.push_back((gpos[j] + grot[j] * bvh.joints[j].end_site) * scale);
    r.parents.push_back(j);
    r.side.push_back(r.side[j]);
  }
  return HasReferenceRoot(m.skeleton) ? DropRoot(r) : r;
}

std::vector<View> ParseViews(const std::vector<std::string>& names) {
  std::vector<View> views;
  for (const std::string& n : names) {
    if (n == "front")
      views.push_back(View::kFront);
    else if (n == "side")
      views.push_back(View::kSide);
    else if (n == "top")
      views.push_back(View::kTop);
    else
      throw ap::tool::UsageError("--views: unknown view '" + n + "' (front, side, top)");
  }
  if (views.empty()) throw ap::tool::UsageError("--views: no views");
  return views;
}

struct Args {
  std::vector<std::string> files;
  std::vector<long> frames;
  double scale = 0;  // 0: guess the unit
  bool rest = false;
  bool overlay = false;
  bool common_frame = false;
  std::vector<std::string> views = {"front", "side", "top"};
  int size = 400;
  double elevation = 12.0;
  double fps = 0;
  std::string caption;
};

int Run(const Args& a) {
  RenderOptions opt;
  opt.views = ParseViews(a.views);
  opt.view_width = opt.view_height = a.size;
  opt.elevation_deg = a.elevation;
  opt.recenter_each_row = !a.common_frame;
  opt.text_scale = a.size >= 300 ? 2 : 1;
  opt.bone_radius_px = std::max(1.0, a.size / 160.0);
  opt.joint_radius_px = std::max(1.5, a.size / 100.0);

  std::vector<std::vector<RenderSkeleton>> rows;
  std::vector<std::string> labels;
  std::string out;
  if (a.rest) {
    if (a.files.size() != 1) {
      std::cerr << "avatarposer render: --rest takes one argument, OUT.png\n";
      return 2;
    }
    out = a.files[0];
    rows.push_back({RenderSkeletonFromRest(Smpl22())});
    opt.caption = a.caption.empty() ? "SMPL-22 REST POSE" : a.caption;
  } else {
    if (a.files.size() != 2) {
      std::cerr << "avatarposer render: want IN.bvh OUT.png (or --rest OUT.png)\n";
      return 2;
    }
    out = a.files[1];
    BvhReadOptions ro;
    ro.fps_override = a.fps;
    const BvhFile bvh = ReadBvh(a.files[0], ro);
    const Motion& m = bvh.motion;
    if (m.num_frames == 0) throw Error(a.files[0] + ": no frames");
    double scale = a.scale;
    std::string unit = "--scale";
    if (!(scale > 0)) {
      const Unit u = GuessUnit(RestExtent(bvh));
      scale = u.metres;
      unit = u.name;
    }
    std::cout << a.files[0] << ": " << m.num_joints() << " joints, " << m.num_frames
              << " frames at " << m.fps << " Hz; unit " << unit << " (" << scale
              << " m), rest size " << RestExtent(bvh) * scale << " m\n";
    std::vector<long> frames = a.frames.empty() ? std::vector<long>{0} : a.frames;
    for (long f : frames)
      if (f < 0 || static_cast<std::size_t>(f) >= m.num_frames)
        throw ap::tool::UsageError("--frames: frame " + std::to_string(f) + " out of range 0.." +
                                   std::to_string(m.num_frames - 1));
    if (frames.size() > 64) throw ap::tool::UsageError("--frames: at most 64 frames");
    for (std::size_t i = 0; i < frames.size(); ++i) {
      const std::size_t f = static_cast<std::size_t>(frames[i]);
      const Rgb color = a.overlay ? PaletteColor(static_cast<int>(i)) : PaletteColor(0);
      RenderSkeleton s = FrameSkeleton(bvh, f, scale, color);
      char label[64];
      std::snprintf(label, sizeof(label), "FRAME %zu  T=%.2f S", f,
                    m.fps > 0 ? static_cast<double>(f) / m.fps : 0.0);
      if (a.overlay) {
        if (rows.empty()) rows.emplace_back();
        rows[0].push_back(std::move(s));
      } else {
        rows.push_back({std::move(s)});
        labels.push_back(label);
      }
    }
    opt.caption = a.caption.empty() ? ap::tool::BaseName(a.files[0]) : a.caption;
  }
  const Image img = RenderFilmstrip(rows, opt, labels);
  WritePng(out, img);
  std::cout << "wrote " << out << " (" << img.width << "x" << img.height << ")\n";
  return 0;
}

Registration reg("render", "Draw BVH frames or the SMPL-22 rest pose to a PNG", [](CLI::App& app) {
  auto a = std::make_shared<Args>();
  app.add_option("files", a->files, "IN.bvh OUT.png (or OUT.png with --rest)")->required();
  app.add_flag("--rest", a->rest, "Draw the SMPL-22 rest pose instead of a file");
  app.add_option("--frames", a->frames, "Frames to draw, one row each (default 0)")->delimiter(',');
  app.add_option("--scale", a->scale,
                 "Metres per file unit (default: guessed from the skeleton's size among m, cm, "
                 "mm, inch and the CMU-ASF unit)");
  app.add_option("--views", a->views, "Views, left to right: front, side, top")->delimiter(',');
  app.add_option("--size", a->size, "Pixels of one (square) view")->check(CLI::Range(64, 2048));
  app.add_option("--elevation", a->elevation, "Downward tilt of front and side views, degrees")
      ->check(ap::tool::FiniteRange(-80.0, 80.0));
  app.add_option("--fps", a->fps, "Frame rate override (for the labels)");
  app.add_option("--caption", a->caption, "Caption (default: the file name)");
  app.add_flag("--overlay", a->overlay, "All frames in one row, one colour each");
  app.add_flag("--common-frame", a->common_frame,
               "Frame all rows together (default: centre each row on its own skeleton, one "
               "scale for all)");
  return [a] { return Run(*a); };
});

}  // namespace
}  // namespace ap::tool
