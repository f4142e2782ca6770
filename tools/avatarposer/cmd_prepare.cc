// avatarposer prepare: build a prepared dataset from BVH takes or AMASS sequences.
#include <iostream>

#include "command.h"
#include "offline/prepare.h"

namespace {
ap::tool::Registration reg(
    "prepare", "Build a training/test dataset (features, targets, ground truth) from mocap",
    [](CLI::App& app) {
      auto o = std::make_shared<ap::PrepareOptions>();
      app.add_option("--source", o->source, "bvh (any humanoid rig) or amass (.npz)")
          ->capture_default_str();
      app.add_option("--root", o->root, "folder the split list is relative to (or to search)");
      app.add_option("--list", o->list, "split list: one relative path per line");
      app.add_option("files", o->files, "input files (instead of --root/--list)");
      app.add_option("--out", o->out, "output dataset file (.apds)")->required();
      app.add_option("--fps", o->fps, "model frame rate")->capture_default_str();
      app.add_option("--fps-override", o->fps_overrides,
                     "FPS or PATTERN=FPS: frame rate for files whose header is wrong");
      app.add_option("--map", o->map, "joint map: auto, bandai, cmu-daz, cmu-31 or a JSON file")
          ->capture_default_str();
      app.add_option("--trackers", o->num_trackers, "3 (head, wrists) or 4 (+ pelvis)")
          ->capture_default_str();
      app.add_option("-j,--threads", o->threads, "worker threads")->capture_default_str();
      app.add_flag("!--no-progress", o->progress, "no progress bar");
      app.footer(
          "Example (P1 training set):\n"
          "  avatarposer prepare --root data/mocap/bandai-namco \\\n"
          "    --list ../shared/data/splits/bandai-namco/train.txt --out "
          "data/prepared/p1-train.apds");
      return [o] {
        const ap::PrepareSummary s = ap::Prepare(*o);
        std::cout << o->out << ": " << ap::FormatSummary(s);
        return 0;
      };
    });
}  // namespace
