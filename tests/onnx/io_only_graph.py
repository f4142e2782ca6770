# make bench's floor for onnxruntime from node (scripts/bench.sh section 8): graphs with the
# exported graphs' inputs and outputs and nothing between them (Identity), so the time of a call
# that computes nothing (binding, tensors in and out) shows beside the network's.
#   python3 io_only_graph.py DIR   reads DIR/reference.json, writes DIR/io_full.onnx, io_step.onnx
import json
import os
import sys

import onnx
from onnx import TensorProto, helper


def graph(inputs, outputs, path):
    """inputs: (name, elem type, shape) each; output i is Identity of input i."""
    nodes = [helper.make_node("Identity", [i[0]], [o]) for i, o in zip(inputs, outputs)]
    values = [helper.make_tensor_value_info(*i) for i in inputs]
    results = [helper.make_tensor_value_info(o, i[1], i[2]) for i, o in zip(inputs, outputs)]
    model = helper.make_model(helper.make_graph(nodes, "io_only", values, results),
                              opset_imports=[helper.make_opsetid("", 17)])
    onnx.checker.check_model(model, full_check=True)
    onnx.save(model, path)


def main(folder):
    with open(os.path.join(folder, "reference.json")) as f:
        r = json.load(f)
    f32, i64 = TensorProto.FLOAT, TensorProto.INT64
    graph([("window", f32, ["batch", "frames", r["input_dim"]])], ["pose"],
          os.path.join(folder, "io_full.onnx"))
    cache = ["batch", r["layers"], r["window"] - 1, r["d_model"]]
    graph([("features", f32, ["batch", r["input_dim"]]), ("past_keys", f32, cache),
           ("past_values", f32, cache), ("past_frames", i64, ["batch"])],
          ["pose", "keys", "values", "frames"], os.path.join(folder, "io_step.onnx"))


if __name__ == "__main__":
    main(sys.argv[1])
