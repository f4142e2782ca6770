# The ONNX export of an AvatarPoser weights file (docs/onnx.md): the full-window network or,
# with --streaming, the layer-cache step with its key/value caches as inputs and outputs; the
# file is checked with onnx.checker (full check) before it is written. `avatarposer onnx` runs
# this module (tools/avatarposer/cmd_onnx.cc).
"""python3 -m avatarposer.onnx_export MODEL.safetensors OUT.onnx [--streaming] [--opset 17]"""

import argparse
import os
import sys
import tempfile
import warnings

OPSETS = (15, 16, 17)


def export(model, out, streaming=False, opset=17):
    """Writes `model` (torch_model.AvatarPoser, eval mode) as ONNX to `out`; returns the sorted
    operator types of the graph. Full window: input "window" [batch, frames, input_dim] (frames
    1..window) -> "pose" [batch, output_dim] at the last frame. Streaming: "features"
    [batch, input_dim], "past_keys" / "past_values" [batch, layers, window - 1, d_model],
    "past_frames" [batch] int64 -> "pose", "keys", "values", "frames" (the next call's past_*)."""
    import onnx
    import torch

    from .torch_model import FullWindow, StreamStep, WeightsError

    if opset not in OPSETS:
        raise WeightsError(f"opset {opset}: the export writes opset 15, 16 or 17")
    a = model.arch
    model.eval()
    if streaming:
        if not model.causal:
            raise WeightsError("--streaming needs the causal (\"streaming\") variant: the paper "
                               "model's layers depend on the whole sliding window, so there is "
                               "no per-layer key/value cache to carry")
        cache = (2, a["layers"], a["window"] - 1, a["d_model"])
        args = (torch.zeros(2, a["input_dim"]), torch.zeros(cache), torch.zeros(cache),
                torch.tensor([0, 3], dtype=torch.int64))
        module = StreamStep(model)
        inputs = ["features", "past_keys", "past_values", "past_frames"]
        outputs = ["pose", "keys", "values", "frames"]
        axes = {n: {0: "batch"} for n in inputs + outputs}
    else:
        args = (torch.zeros(2, a["window"], a["input_dim"]),)
        module = FullWindow(model)
        inputs, outputs = ["window"], ["pose"]
        axes = {"window": {0: "batch", 1: "frames"}, "pose": {0: "batch"}}
    folder = os.path.dirname(os.path.abspath(out))
    if not os.path.isdir(folder):
        raise WeightsError(f"{out}: cannot write: no folder {folder}")
    # Written next to `out` first: a failed check leaves no file behind.
    fd, tmp = tempfile.mkstemp(suffix=".onnx", dir=folder)
    os.close(fd)
    try:
        with torch.no_grad(), warnings.catch_warnings():
            # torch 1.13 warns of its own shape inference of constants, not of this graph.
            warnings.filterwarnings("ignore", "The shape inference of prim::Constant", UserWarning)
            torch.onnx.export(module, args, tmp, input_names=inputs, output_names=outputs,
                              dynamic_axes=axes, opset_version=opset, do_constant_folding=True)
        graph = onnx.load(tmp)
        onnx.checker.check_model(graph, full_check=True)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp's file is private; the result is an ordinary one
        os.replace(tmp, out)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return sorted({node.op_type for node in graph.graph.node})


def main(argv=None):
    p = argparse.ArgumentParser(prog="avatarposer onnx", description=__doc__)
    p.add_argument("model", help="weights file (.safetensors)")
    p.add_argument("out", help="the ONNX file to write")
    p.add_argument("--streaming", action="store_true",
                   help="the one-frame step with its key/value caches (causal variant)")
    p.add_argument("--opset", type=int, default=17, choices=OPSETS, help="ONNX opset (default 17)")
    args = p.parse_args(argv)
    try:
        import onnx  # noqa: F401 (both needed; a clear message when missing)
        import torch  # noqa: F401
    except ImportError as e:
        print(f"avatarposer onnx: needs PyTorch and onnx for Python ({e}); on Debian: "
              "apt-get install python3-torch python3-onnx", file=sys.stderr)
        return 1
    from .torch_model import AvatarPoser, WeightsError

    try:
        model = AvatarPoser.load(args.model, dropout=0.0)
        ops = export(model, args.out, args.streaming, args.opset)
    except (WeightsError, OSError) as e:
        print(f"avatarposer onnx: {e}", file=sys.stderr)
        return 1
    kind = "streaming step" if args.streaming else "full window"
    print(f"wrote {args.out}: {kind} of {args.model} ({model.arch['variant']}), "
          f"opset {args.opset}, "
          f"checked (onnx.checker full); operators: {' '.join(ops)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
