"""Every bad input raises a Python exception that names the argument and what is wrong (never a
crash): ValueError for bad values, FileNotFoundError for missing files, avatarposer.Error (a
RuntimeError) with the library's message for malformed files, TypeError for wrong types."""

import pathlib
import tempfile
import unittest

import numpy as np

import avatarposer as ap
from aptest import TAKE


class ErrorsTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.engine = ap.Engine()
        cls.take = ap.load_motion(TAKE)
        cls.dir = tempfile.TemporaryDirectory()
        cls.tmp = pathlib.Path(cls.dir.name)

    @classmethod
    def tearDownClass(cls):
        cls.dir.cleanup()

    def raises(self, exception, pattern, f, *args, **kwargs):
        with self.assertRaisesRegex(exception, pattern):
            f(*args, **kwargs)

    def file(self, name, text):
        path = self.tmp / name
        path.write_text(text)
        return str(path)

    def test_error_is_a_runtime_error(self):
        self.assertTrue(issubclass(ap.Error, RuntimeError))

    def test_engine_options(self):
        self.raises(ValueError, r"Engine: ik must be 'analytic', 'adam', 'lm' or 'off', not 'maybe'", ap.Engine, ik="maybe")
        self.raises(ValueError, r"Engine: floor must be 'off', 'on' .* not 'sometimes'", ap.Engine, floor="sometimes")
        self.raises(ValueError, r"Engine: floor_y must be a finite height", ap.Engine, floor_y=float("nan"))
        self.raises(ValueError, r"Engine: floor_y must be a finite height within 100 m", ap.Engine, floor_y=1e3)
        self.raises(ValueError, r"Engine: precision must be 'auto', 'f32', 'bf16' or 'int8', not 'f16'", ap.Engine, precision="f16")
        self.raises(ValueError, r"Engine: coords: .*directx", ap.Engine, coords="directx")
        self.raises(TypeError, r"smoothing", ap.Engine, smoothing="yes")

    def test_engine_weights(self):
        self.raises(FileNotFoundError, r"Engine: weights_path '/no/such.safetensors' is not a file", ap.Engine, "/no/such.safetensors")
        self.raises(FileNotFoundError, r"is not a file", ap.Engine, str(self.tmp))
        bad = self.file("bad.safetensors", "junk")
        self.raises(ap.Error, r"bad.safetensors: truncated", ap.Engine, bad)

    def test_push(self):
        e = self.engine
        self.raises(ValueError, r"push: trackers must have shape \(3, 7\) \(px, py, pz, qw, qx, qy, qz per tracker\), got \(2, 7\)", e.push, 0, np.zeros((2, 7)))
        self.raises(ValueError, r"push: trackers must have shape \(3, 7\).*got \(21,\)", e.push, 0, np.zeros(21))
        self.raises(ValueError, r"push: trackers must have shape .*got \(\)", e.push, 0, None)
        self.raises(ValueError, r"push: time_s must be a finite time in seconds, not nan", e.push, float("nan"), np.zeros((3, 7)))
        self.raises(ValueError, r"push: time_s must be a finite time", e.push, float("inf"), np.zeros((3, 7)))
        self.raises(TypeError, r"numpy.ndarray\[numpy.float64\]", e.push, 0, [["a"] * 7] * 3)
        self.raises(TypeError, r"time_s: float", e.push, "now", np.zeros((3, 7)))

    def test_push_handles_bad_samples_without_raising(self):
        # Not errors but tracking problems, as a live stream has them: counted, never crashed on.
        e = ap.Engine()
        k = ap.take_trackers(self.take)[1][0].copy()
        k[1, :3] = np.inf  # a position that is not finite: the tracker counts as lost
        k[2, 3:] = 0  # a zero quaternion: the same
        e.push(0, k)
        e.push(-1, k)  # backwards: dropped
        self.assertEqual(e.stats()["invalid_samples"], 2)
        self.assertEqual(e.stats()["dropped_backwards"], 1)

    def test_push_many(self):
        e = self.engine
        self.raises(ValueError, r"push_many: times must have shape \(T,\), got \(2, 1\)", e.push_many, np.zeros((2, 1)), np.zeros((2, 3, 7)))
        self.raises(ValueError, r"push_many: trackers must have shape \(T, 3, 7\).*got \(4, 3, 7\)", e.push_many, np.zeros(5), np.zeros((4, 3, 7)))
        self.raises(ValueError, r"push_many: trackers must have shape \(T, 3, 7\).*got \(5, 4, 7\)", e.push_many, np.zeros(5), np.zeros((5, 4, 7)))
        times = np.arange(5.0)
        times[3] = np.nan
        self.raises(ValueError, r"push_many: times\[3\] must be a finite time", e.push_many, times, np.zeros((5, 3, 7)))

    def test_calibration(self):
        e = self.engine
        self.raises(ValueError, r"set_calibration: unknown key 'height' \(head_height, wrist_span, device_rotation, device_offset\)", e.set_calibration, {"height": 1.7})
        self.raises(ValueError, r"set_calibration: 'device_rotation' must have shape \(4, 4\).*got \(3, 4\)", e.set_calibration, {"device_rotation": np.zeros((3, 4))})
        self.raises(ValueError, r"set_calibration: 'device_offset' must have shape \(4, 3\)", e.set_calibration, {"device_offset": [1, 2, 3]})
        self.raises(ValueError, r"set_calibration: 'device_offset' is not an array of numbers", e.set_calibration, {"device_offset": "far"})
        self.raises(ValueError, r"set_calibration: .*head device's rotation is zero", e.set_calibration, {"device_rotation": np.zeros((4, 4))})
        self.raises(ValueError, r"set_calibration: .*head", e.set_calibration, {"head_height": 10.0})
        self.raises(ValueError, r"set_calibration: 'head_height' must be a number of metres", e.set_calibration, {"head_height": "tall"})
        self.raises(ValueError, r"set_calibration: head_height and wrist_span must be 0 \(unknown\) or positive", e.set_calibration, {"wrist_span": -1.0})
        offsets = np.zeros((4, 3))
        offsets[1] = [2, 0, 0]
        self.raises(ValueError, r"set_calibration: .*offset", e.set_calibration, {"device_offset": offsets})
        self.raises(TypeError, r"calibration: Optional\[dict\]", e.set_calibration, 5)
        self.assertIsNone(e.get_calibration())  # nothing was set by the failed calls

    def test_stature(self):
        xr = ap.calibration_xr_devices()
        self.raises(ValueError, r"calibration_set_stature: .*stature of 5\.0+ m is not plausible", ap.calibration_set_stature, xr, 5.0)
        self.raises(ValueError, r"calibration_set_stature: .*arm span of 9\.0+ m is not plausible", ap.calibration_set_stature, xr, 1.7, 9.0)
        self.raises(ValueError, r"calibration_set_stature: arm_span_m must be 0 \(unknown\)", ap.calibration_set_stature, xr, 1.7, -1.0)
        self.raises(ValueError, r"calibration_set_stature: unknown key 'x'", ap.calibration_set_stature, {"x": 1}, 1.7)

    def test_tpose(self):
        for seconds in (0.0, -1.0, 61.0, float("nan")):
            self.raises(ValueError, r"begin_tpose: .*\(0, 60\]", self.engine.begin_tpose, seconds)
        self.assertEqual(self.engine.tpose_state()[0], "none")

    def test_motion_constructor(self):
        q = np.tile([1.0, 0, 0, 0], (2, 22, 1))
        t = np.zeros((2, 3))
        self.raises(ValueError, r"Motion: local_rotations must have shape \(T, 22, 4\) \(w, x, y, z\), got \(2, 21, 4\)", ap.Motion, q[:, :21], t, 60)
        self.raises(ValueError, r"Motion: root_translation must have shape \(T, 3\) with T = 2 as local_rotations, got \(1, 3\)", ap.Motion, q, t[:1], 60)
        self.raises(ValueError, r"Motion: local_rotations has no frames", ap.Motion, q[:0], t[:0], 60)
        self.raises(ValueError, r"Motion: fps must be in \(0, 1000\], not 0", ap.Motion, q, t, 0)
        self.raises(ValueError, r"Motion: fps must be in \(0, 1000\], not nan", ap.Motion, q, t, float("nan"))
        zero = q.copy()
        zero[1, 5] = 0
        self.raises(ValueError, r"Motion: local_rotations\[1, 5\] is not a rotation \(zero or not finite\)", ap.Motion, zero, t, 60)
        bad_t = t.copy()
        bad_t[1, 2] = np.inf
        self.raises(ValueError, r"Motion: frame 1, joint 'pelvis' has a non-finite value", ap.Motion, q, bad_t, 60)
        self.raises(ValueError, r"resample: fps must be in \(0, 1000\], not -5", self.take.resample, -5)

    def test_load_motion(self):
        self.raises(FileNotFoundError, r"load_motion: '/no/such.bvh' does not exist", ap.load_motion, "/no/such.bvh")
        self.raises(ValueError, r"load_motion: path must be a \.bvh or an AMASS \.npz, not 'take.fbx'", ap.load_motion, "take.fbx")
        self.raises(ValueError, r"load_motion: fps_override must be 0 \(the file's rate\) or in \(0, 1000\], not -1", ap.load_motion, TAKE, fps_override=-1)
        self.raises(ValueError, r"load_motion: map='none' reads a BVH of SMPL-22's joints .* 31 other joints: use map='auto'", ap.load_motion, TAKE, map="none")
        self.raises(ap.Error, r"nosuch: cannot open the joint map file", ap.load_motion, TAKE, map="nosuch")
        self.raises(ap.Error, r"bad\.bvh:5: unexpected end of file", ap.load_motion, self.file("bad.bvh", "HIERARCHY\nROOT Hips\n{\n OFFSET 0 0\n"))
        npz = self.file("bad.npz", "junk")
        self.raises(ap.Error, r"bad\.npz: not an \.npz", ap.load_motion, npz)
        self.raises(ValueError, r"load_motion: map is for BVH takes; '.*bad.npz' is an AMASS \.npz", ap.load_motion, npz, map="cmu-31")

    def test_save_motion(self):
        self.raises(ValueError, r"save_motion: path must end in \.bvh, \.npz, \.glb or \.gltf, not 'x\.fbx'", ap.save_motion, self.take, "x.fbx")
        self.raises(ap.Error, r"/no/such/x\.bvh: cannot write \(the folder /no/such does not exist\)", ap.save_motion, self.take, "/no/such/x.bvh")
        self.raises(TypeError, r"motion: avatarposer._avatarposer.Motion", ap.save_motion, "take", "x.bvh")

    def test_take_trackers_and_evaluate(self):
        self.raises(ValueError, r"take_trackers: num_trackers must be 3 \(head, wrists\) or 4 \(and the pelvis\), not 5", ap.take_trackers, self.take, 5)
        self.raises(ValueError, r"evaluate: the prediction is at 60\.0+ Hz, the ground truth at 120\.\d+ Hz", ap.evaluate, self.take.resample(60), self.take)
        self.raises(TypeError, r"prediction: avatarposer._avatarposer.Motion", ap.evaluate, 1, self.take)


if __name__ == "__main__":
    unittest.main()
