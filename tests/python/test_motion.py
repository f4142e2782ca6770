"""Motions: load_motion reads a take as `avatarposer retarget` / `run` do, save_motion's .bvh,
.npz and .glb round trips, the Motion constructor and resample, take_trackers against
`avatarposer trackers`, and evaluate against `avatarposer eval`'s JSON on the same take."""

import json
import struct
import tempfile
import unittest

import numpy as np

import avatarposer as ap
from aptest import TAKE, tool


def csv_rows(path):
    return np.loadtxt(path, delimiter=",", skiprows=1)


class MotionTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.take = ap.load_motion(TAKE)
        cls.dir = tempfile.TemporaryDirectory()
        cls.tmp = cls.dir.name

    @classmethod
    def tearDownClass(cls):
        cls.dir.cleanup()

    def test_take(self):
        m = self.take
        self.assertEqual(len(m), 2752)
        self.assertEqual(m.num_frames, 2752)
        self.assertAlmostEqual(m.fps, 120, delta=0.001)
        self.assertEqual(m.joint_names, ap.JOINT_NAMES)
        self.assertEqual(m.parents, ap.PARENTS)
        self.assertEqual(m.positions.shape, (2752, 22, 3))
        self.assertEqual(m.local_rotations.shape, (2752, 22, 4))
        self.assertEqual(m.root_translation.shape, (2752, 3))
        rest_pelvis = ap.Motion(np.tile([1.0, 0, 0, 0], (1, 22, 1)), np.zeros((1, 3)), 60).positions[0, 0]
        np.testing.assert_allclose(m.positions[:, 0], m.root_translation + rest_pelvis, atol=1e-12)
        self.assertEqual(repr(m.resample(60)), "<avatarposer.Motion 1376 frames at 60.0 Hz>")
        self.assertLess(m.positions[..., 1].min(), 0.1)  # the floor at y = 0
        self.assertGreater(m.positions[:, 15, 1].mean(), 1.2)

    def test_load_motion_is_retargets(self):
        tool("retarget", TAKE, f"{self.tmp}/retargeted.bvh")
        r = ap.load_motion(f"{self.tmp}/retargeted.bvh", map="none")
        np.testing.assert_allclose(r.positions, self.take.positions, atol=1e-5)

    def test_bvh_round_trip(self):
        path = f"{self.tmp}/take.bvh"
        ap.save_motion(self.take, path)
        back = ap.load_motion(path, map="none")
        self.assertEqual(len(back), len(self.take))
        self.assertAlmostEqual(back.fps, self.take.fps, delta=1e-3)
        np.testing.assert_allclose(back.positions, self.take.positions, atol=1e-5)
        # map="auto" retargets the SMPL-22 file again (the "smpl" map): close, not exact.
        again = ap.load_motion(path)
        self.assertLess(np.linalg.norm(again.positions - self.take.positions, axis=-1).mean(), 0.02)
        half = ap.load_motion(path, map="none", fps_override=60)
        self.assertEqual(half.fps, 60)

    def test_npz_round_trip(self):
        path = f"{self.tmp}/take.npz"
        ap.save_motion(self.take, path)
        back = ap.load_motion(path)
        self.assertEqual(len(back), len(self.take))
        np.testing.assert_allclose(back.positions, self.take.positions, atol=1e-9)
        dots = np.abs((back.local_rotations * self.take.local_rotations).sum(-1))
        np.testing.assert_allclose(dots, 1, atol=1e-9)
        self.assertEqual(len(ap.load_motion(path, fps_override=60)), 1376)

    def test_glb_and_gltf(self):
        ap.save_motion(self.take, f"{self.tmp}/take.glb")
        with open(f"{self.tmp}/take.glb", "rb") as f:
            magic, version, length = struct.unpack("<4sII", f.read(12))
            chunk_length, chunk_type = struct.unpack("<I4s", f.read(8))
            doc = json.loads(f.read(chunk_length))
        self.assertEqual((magic, version, chunk_type), (b"glTF", 2, b"JSON"))
        self.assertEqual(doc["extras"]["frames"], 2752)
        self.assertEqual([n["name"] for n in doc["nodes"] if n["name"] in ap.JOINT_NAMES], ap.JOINT_NAMES)
        ap.save_motion(self.take, f"{self.tmp}/take.gltf")
        with open(f"{self.tmp}/take.gltf") as f:
            self.assertEqual(json.load(f)["extras"]["fps"], 120)

    def test_constructor_and_resample(self):
        m = ap.Motion(self.take.local_rotations, self.take.root_translation, self.take.fps)
        np.testing.assert_allclose(m.positions, self.take.positions, atol=1e-12)
        # Non-unit quaternions are normalised; lists are taken.
        m2 = ap.Motion(2 * self.take.local_rotations[:3], self.take.root_translation[:3].tolist(), 30)
        np.testing.assert_allclose(m2.positions, self.take.positions[:3], atol=1e-12)
        r = self.take.resample(60)
        self.assertEqual((len(r), r.fps), (1376, 60))
        np.testing.assert_allclose(r.positions[10], self.take.positions[20], atol=1e-3)

    def test_take_trackers_are_avatarposer_trackers(self):
        for n in (3, 4):
            times, trackers = ap.take_trackers(self.take, n)
            self.assertEqual(trackers.shape, (2752, n, 7))
            tool("trackers", TAKE, "--trackers", n, "--out", f"{self.tmp}/joints.csv")
            rows = csv_rows(f"{self.tmp}/joints.csv")
            np.testing.assert_allclose(times, rows[:, 0], atol=1e-6)
            theirs = rows[:, 1:].reshape(-1, n, 7)
            np.testing.assert_allclose(trackers[..., :3], theirs[..., :3], atol=1e-6)
            dots = np.abs((trackers[..., 3:] * theirs[..., 3:]).sum(-1))
            np.testing.assert_allclose(dots, 1, atol=1e-6)
            joints = [15, 20, 21, 0][:n]
            np.testing.assert_allclose(trackers[..., :3], self.take.positions[:, joints], atol=1e-12)

    def test_evaluate_is_avatarposer_eval(self):
        # eval replays a prepared set (the take at 60 Hz) through the engine; here the same take
        # at 60 Hz goes through Engine and evaluate.
        tool("prepare", TAKE, "--out", f"{self.tmp}/take.apds")
        tool("eval", "--data", f"{self.tmp}/take.apds", "--ik", "on", "--floor", "off",
             "--json", f"{self.tmp}/eval.json")
        with open(f"{self.tmp}/eval.json") as f:
            theirs = json.load(f)["ik"]
        gt = self.take.resample(60)
        bodies = ap.Engine().push_many(*ap.take_trackers(gt))
        pred = ap.Motion(bodies["local_rotations"], bodies["root_translation"], 60)
        ours = ap.evaluate(pred, gt)
        self.assertEqual(set(ours), set(theirs) - {"ik", "smoothing", "us_per_frame", "per_sequence"})
        for key in ["mpjpe_cm", "mpjre_deg", "mpjve_cms", "jitter", "hpe_cm", "upe_cm", "lpe_cm",
                    "rootpe_cm", "foot_skate_cms"]:
            self.assertIn(key, ours)
        for key, value in ours.items():
            if key == "joints":
                self.assertEqual(value, ap.JOINT_NAMES)
            elif isinstance(value, list):
                np.testing.assert_allclose(value, theirs[key], rtol=1e-5, atol=1e-4, err_msg=key)
            else:
                self.assertAlmostEqual(value, theirs[key], delta=1e-4 + 1e-5 * abs(value), msg=key)
        # The metrics see a difference: a prediction against itself is all zeros.
        self.assertEqual(ap.evaluate(gt, gt)["mpjpe_cm"], 0)
        self.assertGreater(ours["mpjpe_cm"], 5)


if __name__ == "__main__":
    unittest.main()
