"""Copies an ONNX model with the first axis (the batch) of its inputs and outputs made dynamic.

For a model exported with a fixed batch of 1 whose graph does not otherwise depend on it
(YOLOv5-seg and YOLOv8/YOLO11-seg exports do not; ultralytics' `export(dynamic=True)` makes one
directly): CodeGraph then runs all views of a request that share an input size in one run.
The copy is checked before it is written: a batch of 2 must give what two runs of 1 give.

    python tools/onnx_dynamic_batch.py MODEL.onnx OUT.onnx

Needs `onnx`, `onnxruntime` and `numpy` (bench/requirements.txt pins them).
"""

import sys

import numpy as np
import onnx
import onnxruntime as ort


def main(source: str, target: str) -> None:
    model = onnx.load(source)
    for value in list(model.graph.input) + list(model.graph.output):
        dims = value.type.tensor_type.shape.dim
        if dims:
            dims[0].ClearField("dim_value")
            dims[0].dim_param = "batch"
    onnx.checker.check_model(model)
    data = model.SerializeToString()
    session = ort.InferenceSession(data, providers=["CPUExecutionProvider"])
    feeds = {}
    rng = np.random.default_rng(0)
    for i in session.get_inputs():
        shape = [2] + [d if isinstance(d, int) else 64 for d in i.shape[1:]]
        feeds[i.name] = rng.random(shape, dtype=np.float32)
    together = session.run(None, feeds)
    for b in range(2):
        alone = session.run(None, {k: v[b : b + 1] for k, v in feeds.items()})
        for t, a in zip(together, alone):
            if t.shape[0] != 2 or not np.allclose(t[b : b + 1], a, atol=1e-4):
                sys.exit(f"{source}: the graph depends on the batch size; not written")
    with open(target, "wb") as f:
        f.write(data)
    print(f"{target}: {source} with a dynamic batch axis")


if __name__ == "__main__":
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    main(sys.argv[1], sys.argv[2])
