// avatarposer prepare: build a prepared dataset from BVH takes or AMASS sequences, or every
// dataset of the AMASS protocols (AMASS-P1, 3-fold cross-dataset) from an AMASS root.
#include <iostream>

#include "command.h"
#include "offline/prepare.h"

namespace {
ap::tool::Registration reg(
    "prepare", "Build a training/test dataset (features, targets, ground truth) from mocap",
    [](CLI::App& app) {
      auto o = std::make_shared<ap::PrepareOptions>();
      auto* source = app.add_option("--source", o->source, "bvh (any humanoid rig) or amass (.npz)")
                         ->capture_default_str();
      auto* root =
          app.add_option("--root", o->root, "folder the split list is relative to (or to search)");
      auto* list = app.add_option("--list", o->list, "split list: one relative path per line");
      auto* files = app.add_option("files", o->files, "input files (instead of --root/--list)");
      auto* out = app.add_option("--out", o->out, "output dataset file (.apds)");
      app.add_option("--fps", o->fps, "model frame rate")->capture_default_str();
      auto* fps_override =
          app.add_option("--fps-override", o->fps_overrides,
                         "FPS or PATTERN=FPS: frame rate for files whose header is wrong");
      auto* map =
          app.add_option("--map", o->map, "joint map: auto, bandai, cmu-daz, cmu-31 or a JSON file")
              ->capture_default_str();
      app.add_option("--trackers", o->num_trackers, "3 (head, wrists) or 4 (+ pelvis)")
          ->capture_default_str();
      app.add_option("-j,--threads", o->threads, "worker threads")->capture_default_str();
      app.add_flag("!--no-progress", o->progress, "no progress bar");
      auto* amass_root = app.add_option(
          "--amass-root", o->amass_root,
          "AMASS protocols: the folder holding CMU/, BioMotionLab_NTroje/ (or BMLrub/), "
          "MPI_HDM05/ (or HDM05/); writes every dataset of --protocol to --out-dir");
      auto* splits = app.add_option("--splits", o->splits,
                                    "with --amass-root: the AMASS split lists "
                                    "(../shared/data/splits/amass-protocol1)");
      auto* protocol = app.add_option("--protocol", o->protocol,
                                      "with --amass-root: amass, amass-p1 or amass-cross")
                           ->capture_default_str();
      auto* out_dir =
          app.add_option("--out-dir", o->out_dir, "with --amass-root: folder for the datasets");
      auto* allow_missing = app.add_flag("--allow-missing", o->allow_missing,
                                         "with --amass-root: skip listed files that are missing");
      for (CLI::Option* opt : {source, root, list, files, out, fps_override, map})
        amass_root->excludes(opt);
      for (CLI::Option* opt : {splits, protocol, out_dir, allow_missing}) opt->needs(amass_root);
      app.parse_complete_callback([o] {
        if (o->amass_root.empty() && o->out.empty())
          throw CLI::RequiredError("--out (or --amass-root with --splits and --out-dir)");
        if (!o->amass_root.empty() && o->splits.empty()) throw CLI::RequiredError("--splits");
        if (!o->amass_root.empty() && o->out_dir.empty()) throw CLI::RequiredError("--out-dir");
      });
      app.footer(
          "Example (P1 training set):\n"
          "  avatarposer prepare --root data/mocap/bandai-namco \\\n"
          "    --list ../shared/data/splits/bandai-namco/train.txt --out "
          "data/prepared/p1-train.apds\n"
          "Example (AMASS-P1 and the 3-fold cross-dataset protocol, docs/protocols.md):\n"
          "  avatarposer prepare --amass-root /data/amass \\\n"
          "    --splits ../shared/data/splits/amass-protocol1 --out-dir data/prepared");
      return [o] {
        if (!o->amass_root.empty()) {
          std::cout << ap::FormatSummary(ap::PrepareAmassProtocols(*o));
          return 0;
        }
        const ap::PrepareSummary s = ap::Prepare(*o);
        std::cout << o->out << ": " << ap::FormatSummary(s);
        return 0;
      };
    });
}  // namespace
