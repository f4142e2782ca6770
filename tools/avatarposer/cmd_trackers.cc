// avatarposer trackers: the tracker poses a recorded take implies, as a tracking CSV: the head
// and wrist (and pelvis) joint poses that `run` feeds the engine, or the poses the devices worn
// on that body would report (a headset and controllers, through the inverse of a calibration),
// in any input convention. What a pose sender, the WebXR test and the bindings replay.
#include <cstdio>
#include <memory>

#include "command.h"
#include "core/atomic_file.h"
#include "offline/take_trackers.h"
#include "runtime/calibration.h"
#include "runtime/coords.h"

namespace {

ap::tool::Registration reg(
    "trackers", "Write the tracker (or device) poses of a BVH take as a tracking CSV",
    [](CLI::App& app) {
      struct Args {
        std::string input, out, devices = "joints", coords = "smpl", map = "auto";
        double fps_override = 0;
        int trackers = 3;
      };
      auto a = std::make_shared<Args>();
      app.add_option("input", a->input, "BVH take (any rig with a joint map)")->required();
      app.add_option("--out", a->out, "tracking CSV to write (docs/formats.md)")->required();
      app.add_option("--devices", a->devices,
                     "joints: the joints' own poses (what run feeds the engine); xr: the "
                     "OpenXR headset (view pose) and controller grips worn on that body "
                     "(ap_calibration_xr_devices); FILE: a calibration JSON's devices")
          ->capture_default_str();
      app.add_option("--coords", a->coords, "convention of the output: smpl, openxr or unity")
          ->check(CLI::IsMember({"smpl", "openxr", "unity"}))
          ->capture_default_str();
      app.add_option("--trackers", a->trackers, "3 (head, wrists) or 4 (and the pelvis)")
          ->check(CLI::IsMember({3, 4}))
          ->capture_default_str();
      app.add_option("--map", a->map, "joint map (auto, bandai, cmu-daz, cmu-31, smpl, FILE)")
          ->capture_default_str();
      app.add_option("--fps-override", a->fps_override,
                     "frame rate of a take whose header is wrong")
          ->check(ap::tool::FiniteRange(1.0, 1000.0));
      app.footer(
          "Examples:\n"
          "  avatarposer trackers /usr/share/assimp/models/BVH/01_01.bvh --out joints.csv\n"
          "  avatarposer trackers 01_01.bvh --devices xr --coords openxr --out quest.csv\n"
          "The devices' poses go back through the same calibration: `avatarposer run --input "
          "quest.csv --calibration xr --coords openxr` gives the body of `run --input 01_01.bvh`.");
      return [a] {
        const ap::Coords coords = ap::ParseCoords(a->coords);
        ap::Calibration cal = ap::Calibration::JointPoses();
        if (a->devices == "xr")
          cal = ap::Calibration{};
        else if (a->devices != "joints")
          cal = ap::LoadCalibration(a->devices);
        ap::TakeTrackers take = ap::TrackersFromBvh(a->input, a->map, a->fps_override, a->trackers);
        for (ap::TrackerFrame& f : take.tracking.frames) {
          f = cal.JointsToDevices(f);
          for (ap::TrackerSample& s : f.trackers) {
            s.position = ap::ConvertPosition(coords, s.position);
            s.rotation = ap::ConvertRotation(coords, s.rotation);
          }
        }
        ap::WriteFileAtomic(a->out, ap::FormatTrackingCsv(take.tracking));
        std::printf("%s: %zu frames of %d trackers (%s, %s coordinates) over %.2f s\n",
                    a->out.c_str(), take.tracking.frames.size(), take.tracking.num_trackers,
                    a->devices.c_str(), ap::CoordsName(coords),
                    take.tracking.frames.empty() ? 0.0 : take.tracking.frames.back().time);
        return 0;
      };
    });

}  // namespace
