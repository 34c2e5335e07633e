"""Writes tests/models/tiny.onnx and tiny_io.txt: a small fixed-weight model and onnxruntime's
(Python) output for a fixed input, which the C++ loader test (cpp/tests/test_ort_session.cpp)
reproduces. Rerun after changing it: python tests/models/make_tiny_onnx.py
"""
import os
from pathlib import Path

os.environ.setdefault("ORT_DISABLE_TELEMETRY", "1")

import numpy as np  # noqa: E402
import onnx  # noqa: E402
from onnx import TensorProto, helper, numpy_helper  # noqa: E402

HERE = Path(__file__).resolve().parent


def build() -> onnx.ModelProto:
    rng = np.random.default_rng(7)
    w = rng.standard_normal((8, 4)).astype(np.float32)
    b = rng.standard_normal(4).astype(np.float32)
    nodes = [
        helper.make_node("MatMul", ["x", "w"], ["h"]),
        helper.make_node("Add", ["h", "b"], ["z"]),
        helper.make_node("Tanh", ["z"], ["y"]),
    ]
    graph = helper.make_graph(
        nodes, "tiny",
        [helper.make_tensor_value_info("x", TensorProto.FLOAT, [2, 8])],
        [helper.make_tensor_value_info("y", TensorProto.FLOAT, [2, 4])],
        initializer=[numpy_helper.from_array(w, "w"), numpy_helper.from_array(b, "b")],
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    onnx.checker.check_model(model)
    return model


def main() -> None:
    import onnxruntime as ort

    model = build()
    path = HERE / "tiny.onnx"
    onnx.save(model, path)
    x = np.linspace(-1.0, 1.0, 16, dtype=np.float32).reshape(2, 8)
    y = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"]).run(None, {"x": x})[0]
    with open(HERE / "tiny_io.txt", "w") as f:
        f.write("# input x [2, 8], then onnxruntime (Python) output y [2, 4]\n")
        f.write(" ".join(f"{v:.9g}" for v in x.ravel()) + "\n")
        f.write(" ".join(f"{v:.9g}" for v in y.ravel()) + "\n")


if __name__ == "__main__":
    main()
