"""The Engine against `avatarposer run` on CMU 01_01 (the same bodies, the same scores), push
against push_many, lost trackers, coordinate conventions, calibration and the T-pose capture, and
the GIL released while the engine works."""

import re
import tempfile
import threading
import time
import unittest

import numpy as np

import avatarposer as ap
from aptest import SOURCE, TAKE, run_take, tool


class EngineTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.take = ap.load_motion(TAKE)
        cls.times, cls.trackers = ap.take_trackers(cls.take)

    def bodies(self, **options):
        return ap.Engine(**options).push_many(self.times, self.trackers)

    def test_bodies_and_scores_are_runs(self):
        # run's defaults: the analytic IK, the model's filter, the floor IK on.
        out, run_times, run_positions = run_take()
        b = self.bodies(floor="on")
        self.assertEqual(b["positions"].shape, run_positions.shape)
        np.testing.assert_allclose(b["time"], run_times, atol=1e-6)
        mpjpe_cm = 100 * np.linalg.norm(b["positions"] - run_positions, axis=-1).mean()
        self.assertLess(mpjpe_cm, 0.01)
        pred = ap.Motion(b["local_rotations"], b["root_translation"], 60)
        np.testing.assert_allclose(pred.positions, b["positions"], atol=1e-9)
        m = ap.evaluate(pred, self.take.resample(60))
        line = re.search(r"accuracy against the take's own body \((\d+) frames\): (.*)", out)
        self.assertIsNotNone(line, out)
        printed = [float(x) for x in re.findall(r"-?\d+\.\d+", line.group(2))]
        keys = ["mpjpe_cm", "mpjre_deg", "mpjve_cms", "hpe_cm", "lpe_cm", "jitter", "jitter_gt"]
        self.assertEqual(len(printed), len(keys), line.group(0))
        for key, value in zip(keys, printed):
            self.assertAlmostEqual(m[key], value, delta=0.0051, msg=key)
        self.assertEqual(m["n_frames"], int(line.group(1)))

    def test_four_input_model_is_runs(self):
        model = str(SOURCE / "models" / "avatarposer-4input.safetensors")
        _, _, run_positions = run_take("--model", model)
        e = ap.Engine(model, floor="on")
        self.assertEqual(e.num_trackers, 4)
        b = e.push_many(*ap.take_trackers(self.take, 4))
        self.assertLess(100 * np.linalg.norm(b["positions"] - run_positions, axis=-1).mean(), 0.01)

    def test_options_change_the_bodies_as_run_flags_do(self):
        _, _, run_no_ik = run_take("--ik", "off", "--smoothing", "off")
        b = self.bodies(ik="off", smoothing=False)
        self.assertLess(100 * np.linalg.norm(b["positions"] - run_no_ik, axis=-1).mean(), 0.01)
        # The default floor is off, unlike run's: different bodies, the same hands.
        b_off = self.bodies()
        b_on = self.bodies(floor="on")
        self.assertGreater(np.abs(b_off["positions"] - b_on["positions"]).max(), 1e-3)

    def test_push_gives_push_many_bodies(self):
        e = ap.Engine()
        self.assertIsNone(e.pose())
        n = 200
        made = [e.push(t, k) for t, k in zip(self.times[:n], self.trackers[:n])]
        b = ap.Engine().push_many(self.times[:n], self.trackers[:n])
        self.assertEqual(sum(made), len(b["time"]))
        p = e.pose()
        self.assertEqual(p["time"], b["time"][-1])
        for key in ["positions", "local_rotations", "global_rotations", "root_translation"]:
            self.assertEqual(p[key].shape, b[key].shape[1:], key)
            np.testing.assert_allclose(p[key], b[key][-1], atol=1e-12, err_msg=key)
        self.assertIs(p["tracking"], True)
        self.assertEqual(e.stats()["frames_in"], n)
        e.reset()
        self.assertEqual(e.push(self.times[n], self.trackers[n]), 1)
        none = e.push_many(np.zeros(0), np.zeros((0, 3, 7)))
        self.assertEqual(none["positions"].shape, (0, 22, 3))
        self.assertEqual(none["tracking"].shape, (0,))

    def test_rotations_are_unit_and_compose(self):
        b = self.bodies()
        for key in ["local_rotations", "global_rotations"]:
            np.testing.assert_allclose(np.linalg.norm(b[key], axis=-1), 1, atol=1e-9)
        # The pelvis' local rotation is its global orientation.
        dots = np.abs((b["local_rotations"][:, 0] * b["global_rotations"][:, 0]).sum(-1))
        np.testing.assert_allclose(dots, 1, atol=1e-9)
        self.assertEqual(ap.JOINT_NAMES[15], "head")
        # The hands are on the tracked wrists (analytic IK).
        k = self.trackers[::2][: len(b["time"])]
        np.testing.assert_allclose(b["positions"][:, 20], k[:, 1, :3], atol=1e-3)

    def test_lost_tracker_row_of_nan(self):
        trackers = self.trackers[:400].copy()
        trackers[200:260, 1] = np.nan  # the left controller lost for half a second
        b = ap.Engine().push_many(self.times[:400], trackers)
        lost = ~b["tracking"]
        self.assertTrue(lost.any())
        self.assertFalse(lost[:95].any())
        self.assertTrue(np.isfinite(b["positions"]).all())
        # Held: the left wrist stays near where it was while lost.
        i = np.nonzero(lost)[0][5]
        self.assertLess(np.linalg.norm(b["positions"][i, 20] - trackers[199, 1, :3]), 0.05)

    def test_coords_openxr(self):
        # OpenXR: a half turn about +Y; the same body comes back turned.
        flip_p = np.array([-1, 1, -1])
        flip_q = np.array([1, -1, 1, -1])
        k = self.trackers[:300].copy()
        k[..., :3] *= flip_p
        k[..., 3:] *= flip_q
        b = ap.Engine(coords="openxr").push_many(self.times[:300], k)
        ref = ap.Engine().push_many(self.times[:300], self.trackers[:300])
        np.testing.assert_allclose(b["positions"], ref["positions"] * flip_p, atol=1e-9)
        np.testing.assert_allclose(b["root_translation"], ref["root_translation"] * flip_p, atol=1e-9)
        # (q and -q are one rotation.)
        dots = (b["global_rotations"] * ref["global_rotations"] * flip_q).sum(-1)
        np.testing.assert_allclose(np.abs(dots), 1, atol=1e-9)
        self.assertEqual(ap.Engine(coords="openxr").coords, "openxr")

    def test_xr_devices_give_the_joint_bodies(self):
        # avatarposer trackers --devices xr: the OpenXR headset and grips worn on the take's body;
        # through the XR calibration, the body of the joint poses comes back (in OpenXR's frame).
        with tempfile.TemporaryDirectory() as d:
            tool("trackers", TAKE, "--devices", "xr", "--coords", "openxr", "--out", f"{d}/xr.csv")
            rows = np.loadtxt(f"{d}/xr.csv", delimiter=",", skiprows=1)
        e = ap.Engine(coords="openxr")
        e.set_calibration(ap.calibration_xr_devices())
        b = e.push_many(rows[:, 0], rows[:, 1:].reshape(-1, 3, 7))
        ref = self.bodies()
        self.assertLess(np.abs(b["positions"] - ref["positions"] * [-1, 1, -1]).max(), 1e-4)

    def test_calibration(self):
        e = ap.Engine()
        self.assertIsNone(e.get_calibration())
        xr = ap.calibration_xr_devices()
        self.assertEqual(set(xr), {"head_height", "wrist_span", "device_rotation", "device_offset"})
        self.assertEqual(xr["device_rotation"].shape, (4, 4))
        self.assertEqual(xr["device_offset"].shape, (4, 3))
        np.testing.assert_allclose(xr["device_offset"][0], [0, -0.07, -0.09], atol=1e-9)
        sized = ap.calibration_set_stature(xr, 1.80, 1.82)
        self.assertAlmostEqual(sized["head_height"], 0.936 * 1.80 - 0.07, places=9)
        self.assertAlmostEqual(sized["wrist_span"], 1.82 - 2 * 0.108 * 1.80, places=9)
        self.assertEqual(xr["head_height"], 0)  # a copy: the argument is left as it was
        e.set_calibration(sized)
        got = e.get_calibration()
        for key in sized:
            np.testing.assert_allclose(got[key], sized[key], atol=1e-9, err_msg=key)
        hands = ap.calibration_xr_hands()
        self.assertGreater(np.abs(hands["device_rotation"] - xr["device_rotation"]).max(), 0.1)
        e.set_calibration(None)
        self.assertIsNone(e.get_calibration())
        # A partial dict: the rest is no calibration (the trackers are the joints).
        e.set_calibration({"head_height": np.float32(1.45)})
        self.assertAlmostEqual(e.get_calibration()["head_height"], 1.45, places=6)
        np.testing.assert_allclose(e.get_calibration()["device_offset"], 0)

    def test_tpose_capture(self):
        e = ap.Engine()
        self.assertEqual(e.tpose_state(), ("none", ""))
        e.begin_tpose(0.5)
        self.assertEqual(e.tpose_state()[0], "capturing")
        # A T-pose of SMPL's rest (arms out along x, palms down), its feet on the floor y = 0.
        identity = np.tile([1.0, 0, 0, 0], (1, 22, 1))
        feet = ap.Motion(identity, np.zeros((1, 3)), 60).positions[0, [10, 11], 1].min()
        rest = ap.Motion(identity, [[0, -feet, 0]], 60)
        _, k = ap.take_trackers(rest)
        for i in range(30):  # 0.5 s: captured, no bodies
            self.assertEqual(e.push(i / 60, k[0]), 0)
        self.assertEqual(e.push(0.5, k[0]), 1)
        state, message = e.tpose_state()
        self.assertEqual(state, "done", message)
        self.assertIn("head", message)
        cal = e.get_calibration()
        self.assertGreater(cal["head_height"], 1.2)
        # A capture of nothing usable fails and keeps the calibration.
        e.begin_tpose(0.2)
        lost = np.full_like(k[0], np.nan)
        for i in range(30):
            e.push(2 + i / 60, lost)
        self.assertEqual(e.tpose_state()[0], "failed")
        self.assertEqual(e.get_calibration()["head_height"], cal["head_height"])

    def test_threads(self):
        # Engines on two threads at once give the bodies they give alone; two threads on one
        # engine take turns (every frame counted, nothing torn).
        ref = self.bodies()
        engines = [ap.Engine(), ap.Engine()]
        results = [None, None]

        def run(i):
            results[i] = engines[i].push_many(self.times, self.trackers)

        threads = [threading.Thread(target=run, args=(i,)) for i in range(2)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        for r in results:
            np.testing.assert_array_equal(r["positions"], ref["positions"])
        shared = ap.Engine()
        halves = [(self.times[:1000], self.trackers[:1000]), (self.times[1000:2000], self.trackers[1000:2000])]
        threads = [threading.Thread(target=shared.push_many, args=h) for h in halves]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        self.assertEqual(shared.stats()["frames_in"], 2000)

    def test_push_many_releases_the_gil(self):
        e = ap.Engine()
        done = threading.Event()
        spent = []

        def work():
            t0 = time.perf_counter()
            e.push_many(self.times, self.trackers)
            spent.append(time.perf_counter() - t0)
            done.set()

        worker = threading.Thread(target=work)
        last, gap = time.perf_counter(), 0.0
        worker.start()
        while not done.is_set():
            now = time.perf_counter()
            gap, last = max(gap, now - last), now
        worker.join()
        # Held for the whole call, the GIL would stop this loop for all of it.
        self.assertGreater(spent[0], 0.1)
        self.assertLess(gap, spent[0] / 3)


if __name__ == "__main__":
    unittest.main()
