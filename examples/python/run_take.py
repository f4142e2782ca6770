"""A take through the engine, scored: python3 run_take.py [TAKE.bvh] (docs/python.md)."""
import sys

import avatarposer as ap

path = sys.argv[1] if len(sys.argv) > 1 else "/usr/share/assimp/models/BVH/01_01.bvh"
take = ap.load_motion(path)  # any rig, retargeted to SMPL-22 as `avatarposer run` does
times, trackers = ap.take_trackers(take)  # the head and wrist poses: (T,), (T, 3, 7)
bodies = ap.Engine().push_many(times, trackers)  # every 60 Hz body, as arrays
prediction = ap.Motion(bodies["local_rotations"], bodies["root_translation"], fps=60)
m = ap.evaluate(prediction, take.resample(60))
print(f"{len(prediction)} frames: MPJPE {m['mpjpe_cm']:.2f} cm, MPJRE {m['mpjre_deg']:.2f} deg, "
      f"hands {m['hpe_cm']:.2f} cm, lower body {m['lpe_cm']:.2f} cm, jitter {m['jitter']:.2f}")
ap.save_motion(prediction, "body.glb")  # for Blender or three.js
