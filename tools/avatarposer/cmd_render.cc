// `avatarposer render`: draws BVH frames (or the SMPL-22 rest pose) to a PNG with the software
// renderer of viz/render.h: front, side and top views, one row per frame.
//   avatarposer render IN.bvh OUT.png [--frames 0,60,120] [--scale S] [--views front,side,top]
//   avatarposer render --rest OUT.png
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
      const BvhUnit u = GuessBvhUnit(bvh);
      scale = u.metres;
      unit = u.name;
    }
    std::cout << a.files[0] << ": " << m.num_joints() << " joints, " << m.num_frames
              << " frames at " << m.fps << " Hz; unit " << unit << " (" << scale
              << " m), rest size " << BvhRestExtent(bvh) * scale << " m\n";
    std::vector<long> frames = a.frames.empty() ? std::vector<long>{0} : a.frames;
    for (long f : frames)
      if (f < 0 || static_cast<std::size_t>(f) >= m.num_frames)
        throw ap::tool::UsageError("--frames: frame " + std::to_string(f) + " out of range 0.." +
                                   std::to_string(m.num_frames - 1));
    if (frames.size() > 64) throw ap::tool::UsageError("--frames: at most 64 frames");
    for (std::size_t i = 0; i < frames.size(); ++i) {
      const std::size_t f = static_cast<std::size_t>(frames[i]);
      const Rgb color = a.overlay ? PaletteColor(static_cast<int>(i)) : PaletteColor(0);
      RenderSkeleton s = RenderSkeletonFromBvh(bvh, f, scale, color);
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
