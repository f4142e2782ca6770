"""AvatarPoser in C++: a full body (SMPL-22) from a VR headset and two controllers.

The C++ engine and tools behind numpy arrays (docs/python.md):

    import avatarposer as ap
    take = ap.load_motion("01_01.bvh")              # any rig, retargeted as `avatarposer run` does
    times, trackers = ap.take_trackers(take)        # head and wrists, (T,), (T, 3, 7)
    bodies = ap.Engine().push_many(times, trackers) # every 60 Hz body, as arrays
    pred = ap.Motion(bodies["local_rotations"], bodies["root_translation"], 60)
    print(ap.evaluate(pred, take.resample(60))["mpjpe_cm"])

This file imports the compiled module only: optional parts that need other packages (the
PyTorch model, the ONNX export) are submodules imported by name.
"""

from ._avatarposer import (
    JOINT_NAMES,
    NUM_JOINTS,
    PARENTS,
    Engine,
    Error,
    Motion,
    calibration_set_stature,
    calibration_xr_devices,
    calibration_xr_hands,
    default_model,
    evaluate,
    load_motion,
    save_motion,
    take_trackers,
)

__version__ = "0.1.0"

__all__ = [
    "JOINT_NAMES",
    "NUM_JOINTS",
    "PARENTS",
    "Engine",
    "Error",
    "Motion",
    "calibration_set_stature",
    "calibration_xr_devices",
    "calibration_xr_hands",
    "default_model",
    "evaluate",
    "load_motion",
    "save_motion",
    "take_trackers",
]
