# The PyTorch model (bindings/python/avatarposer/torch_model.py) against our engine: the
# engine's outputs on CMU 01_01 (onnx_reference dump, in $AP_ONNX_OUT) within 1e-4 for full
# windows and streaming steps; a training step lowers the loss; weights written back load in the
# engine (its self-check) and run as the fine-tuned model; bad files and exports are refused.
# Run by ctest as onnx_torch_model (tests/onnx/CMakeLists.txt).
import json
import os
import shutil
import subprocess
import tempfile
import unittest

import numpy as np
import torch

from avatarposer import onnx_export
from avatarposer.torch_model import AvatarPoser, FullWindow, WeightsError, read_safetensors, write_safetensors

OUT = os.environ["AP_ONNX_OUT"]
MODEL = os.environ["AP_MODEL"]
REFERENCE = os.environ["AP_ONNX_REFERENCE"]
TOL = 1e-4


def reference(dir=OUT):
    with open(os.path.join(dir, "reference.json")) as f:
        ref = json.load(f)
    return ref, lambda name, *shape: torch.from_numpy(np.fromfile(os.path.join(dir, name), "<f4").reshape(shape))


def dump(model_path, dir):
    """The engine's reference outputs for a weights file (its load runs the self-check)."""
    os.makedirs(dir, exist_ok=True)
    p = subprocess.run([REFERENCE, "dump", model_path, dir], capture_output=True, text=True)
    if p.returncode:
        raise AssertionError(f"onnx_reference dump {model_path}: {p.stderr}")
    return reference(dir)


def worst(a, b):
    return (a - b).abs().max().item()


class TorchModelMatchesEngine(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.model = AvatarPoser.load(MODEL)
        cls.ref, read = reference()
        cls.read = staticmethod(read)
        cls.tmp = tempfile.mkdtemp()

    @classmethod
    def tearDownClass(cls):
        shutil.rmtree(cls.tmp)

    def test_full_window(self):
        r, read = self.ref, self.read
        F, W, O = r["input_dim"], r["window"], r["output_dim"]
        with torch.no_grad():
            got = FullWindow(self.model)(read("windows.f32", r["windows"], W, F))
            every = self.model(read("windows.f32", r["windows"], W, F))  # all frames, causal
            short = FullWindow(self.model)(read("short_window.f32", 1, r["short_frames"], F))
        d = worst(got, read("window_out.f32", r["windows"], O))
        print(f"\ntorch full window vs engine: max |diff| {d:.2e}; "
              f"{r['short_frames']}-frame window {worst(short, read('short_out.f32', 1, O)):.2e}")
        self.assertLess(d, TOL)
        self.assertLess(worst(every[:, -1], got), TOL)
        self.assertLess(worst(short, read("short_out.f32", 1, O)), TOL)

    def test_streaming_steps(self):
        # Two streams in one batch: row 0 from the first frame, row 1 reset at frame late_start.
        r, read = self.ref, self.read
        F, W, O, T, L = r["input_dim"], r["window"], r["output_dim"], r["stream_frames"], r["late_start"]
        x, want = read("stream_in.f32", T, F), read("stream_out.f32", T, O)
        keys = values = torch.zeros(2, r["layers"], W - 1, r["d_model"])
        frames = torch.zeros(2, dtype=torch.int64)
        got, late = [], []
        with torch.no_grad():
            for t in range(T):
                if t == L:
                    keys, values = keys.clone(), values.clone()
                    keys[1], values[1], frames[1] = 0, 0, 0
                rows = torch.cat([x[t : t + 1], x[t : t + 1] if t >= L else torch.zeros(1, F)])
                out, keys, values, frames = self.model.step(rows, keys, values, frames)
                got.append(out[:1])
                late += [out[1:]] if t >= L else []
        d = worst(torch.cat(got), want)
        d_late = worst(torch.cat(late), read("late_out.f32", T - L, O))
        print(f"\ntorch streaming steps vs engine: {T} steps, max |diff| {d:.2e}; "
              f"a stream from frame {L} in the same batch {d_late:.2e}")
        self.assertLess(d, TOL)
        self.assertLess(d_late, TOL)
        self.assertEqual(frames.tolist(), [W - 1, W - 1])

    def test_fine_tune_and_write_back(self):
        r, read = self.ref, self.read
        F, W, O = r["input_dim"], r["window"], r["output_dim"]
        model = AvatarPoser.load(MODEL)  # its own copy, with the config's dropout
        torch.manual_seed(0)
        x, target = read("windows.f32", r["windows"], W, F), read("window_targets.f32", r["windows"], O)
        opt = torch.optim.Adam(model.parameters(), lr=1e-4)

        def loss():  # L1 to the take's own poses, as the trainer's rotation terms
            return (FullWindow(model)(x) - target).abs().mean()

        with torch.no_grad():
            before = loss().item()
        model.train()  # dropout on
        opt.zero_grad()
        loss().backward()
        self.assertTrue(all(p.grad is not None and p.grad.abs().sum() > 0 for p in model.parameters()))
        opt.step()
        model.eval()
        with torch.no_grad():
            after = loss().item()
        print(f"\none Adam step (lr 1e-4) on 01_01's windows: L1 loss {before:.5f} -> {after:.5f}")
        self.assertLess(after, before)

        path = os.path.join(self.tmp, "tuned.safetensors")
        model.save(path, iteration=1501)
        _, meta = read_safetensors(path)
        self.assertEqual(meta["iteration"], "1501")
        tuned_ref, tuned_read = dump(path, os.path.join(self.tmp, "tuned"))
        with torch.no_grad():
            got = FullWindow(model)(x)
        engine = tuned_read("window_out.f32", r["windows"], O)
        self.assertLess(worst(got, engine), TOL)
        self.assertGreater(worst(engine, read("window_out.f32", r["windows"], O)), 1e-3)
        # and back into PyTorch: the same network
        again = AvatarPoser.load(path)
        with torch.no_grad():
            self.assertLess(worst(FullWindow(again)(x), got), 1e-6)

    def with_random_head(self, key, head, extra):
        """The shipped weights with a (random) extra head switched on by config key `key`:
        `extra` more outputs; engine and PyTorch agree on windows and streaming steps."""
        base = AvatarPoser.load(MODEL)
        torch.manual_seed(1)
        model = AvatarPoser(dict(base.arch, **{key: True})).eval()
        missing = model.load_state_dict(base.state_dict(), strict=False).missing_keys
        self.assertTrue(missing and all(k.startswith(head + ".") for k in missing))
        config = json.loads(base.metadata["config"])
        config["model"][key] = True
        model.metadata = dict(base.metadata, config=json.dumps(config))
        path = os.path.join(self.tmp, head + ".safetensors")
        model.save(path)
        r, read = dump(path, os.path.join(self.tmp, head))
        self.assertEqual(r["output_dim"], base.output_dim + extra)
        F, W, O, T = r["input_dim"], r["window"], r["output_dim"], r["stream_frames"]
        with torch.no_grad():
            got = FullWindow(model)(read("windows.f32", r["windows"], W, F))
            keys = values = torch.zeros(1, r["layers"], W - 1, r["d_model"])
            frames, steps, x = torch.zeros(1, dtype=torch.int64), [], read("stream_in.f32", T, F)
            for t in range(T):
                out, keys, values, frames = model.step(x[t : t + 1], keys, values, frames)
                steps.append(out)
        self.assertLess(worst(got, read("window_out.f32", r["windows"], O)), TOL)
        self.assertLess(worst(torch.cat(steps), read("stream_out.f32", T, O)), TOL)

    def test_translation_ablation(self):
        # The pelvis position relative to the head: 3 more outputs.
        self.with_random_head("predict_translation", "translation_decoder", 3)

    def test_foot_contacts(self):
        # The feet's contact logits: 2 more outputs, after the translation's.
        self.with_random_head("foot_contacts", "foot_contact_decoder", 2)

    def test_paper_variant(self):
        # The shipped weights run as the paper variant (full attention): engine and PyTorch agree.
        model = AvatarPoser.load(MODEL)
        model.arch["variant"], model.causal = "paper", False
        config = json.loads(model.metadata["config"])
        config["model"]["variant"] = "paper"
        model.metadata.update(variant="paper", config=json.dumps(config))
        path = os.path.join(self.tmp, "paper.safetensors")
        model.save(path)
        r, read = dump(path, os.path.join(self.tmp, "paper"))
        with torch.no_grad():
            got = AvatarPoser.load(path)(read("windows.f32", r["windows"], r["window"], r["input_dim"]))
        self.assertLess(worst(got, read("window_out.f32", r["windows"], r["output_dim"])), TOL)
        with self.assertRaisesRegex(WeightsError, "--streaming needs the causal"):
            onnx_export.export(model, os.path.join(self.tmp, "paper.onnx"), streaming=True)
        self.assertFalse(os.path.exists(os.path.join(self.tmp, "paper.onnx")))


class BadInput(unittest.TestCase):
    """Each refused file or request, with its message."""

    @classmethod
    def setUpClass(cls):
        cls.tmp = tempfile.mkdtemp()
        cls.tensors, cls.meta = read_safetensors(MODEL)

    @classmethod
    def tearDownClass(cls):
        shutil.rmtree(cls.tmp)

    def write(self, name, tensors=None, meta=None):
        path = os.path.join(self.tmp, name)
        write_safetensors(path, self.tensors if tensors is None else tensors,
                          self.meta if meta is None else meta)
        return path

    def refused(self, path, message):
        with self.assertRaisesRegex(WeightsError, message):
            AvatarPoser.load(path)

    def test_missing_file(self):
        self.refused(os.path.join(self.tmp, "none.safetensors"), "cannot read")

    def test_truncated(self):
        path = os.path.join(self.tmp, "cut.safetensors")
        with open(MODEL, "rb") as f, open(path, "wb") as g:
            g.write(f.read(1000))
        self.refused(path, "header of .* bytes announced")
        with open(path, "wb") as g:
            g.write(b"abc")
        self.refused(path, "not a safetensors file")

    def test_header_not_json(self):
        path = os.path.join(self.tmp, "text.safetensors")
        with open(path, "wb") as g:
            g.write((4).to_bytes(8, "little") + b"{{{{")
        self.refused(path, "not JSON")

    def raw(self, name, header, body=b""):
        path = os.path.join(self.tmp, name)
        text = json.dumps(header).encode()
        with open(path, "wb") as g:
            g.write(len(text).to_bytes(8, "little") + text + body)
        return path

    def test_bad_tensor_entries(self):
        self.refused(self.raw("dtype.safetensors", {"a": {"dtype": "I32", "shape": [1],
                                                           "data_offsets": [0, 4]}}, b"xxxx"),
                     "'a': dtype must be F32 or F16")
        self.refused(self.raw("range.safetensors", {"a": {"dtype": "F32", "shape": [2],
                                                           "data_offsets": [0, 8]}}, b"xxxx"),
                     "'a': data_offsets \\[0, 8\\] do not fit F32 x \\[2\\]")
        self.refused(self.raw("list.safetensors", []), "not a JSON object")

    def test_no_config(self):
        meta = {k: v for k, v in self.meta.items() if k != "config"}
        self.refused(self.write("noconfig.safetensors", meta=meta), "no training config")

    def test_baseline_variant(self):
        config = json.loads(self.meta["config"])
        config["model"]["variant"] = "gru"
        self.refused(self.write("gru.safetensors", meta={**self.meta, "config": json.dumps(config)}),
                     "not the baselines")

    def test_missing_and_misshapen_tensor(self):
        t = dict(self.tensors)
        del t["stabilizer.2.bias"]
        self.refused(self.write("missing.safetensors", tensors=t), "missing \\['stabilizer.2.bias'\\]")
        t = {**self.tensors, "stabilizer.2.bias": np.zeros(5, np.float32)}
        self.refused(self.write("shape.safetensors", tensors=t), "'stabilizer.2.bias' has shape \\[5\\]")

    def test_damaged_weights_fail_the_self_check(self):
        t = {**self.tensors, "stabilizer.2.bias": self.tensors["stabilizer.2.bias"] + 0.1}
        self.refused(self.write("damaged.safetensors", tensors=t), "self-check fails")

    def test_bad_opset(self):
        with self.assertRaisesRegex(WeightsError, "opset 14"):
            onnx_export.export(AvatarPoser.load(MODEL), os.path.join(self.tmp, "x.onnx"), opset=14)


if __name__ == "__main__":
    unittest.main()
