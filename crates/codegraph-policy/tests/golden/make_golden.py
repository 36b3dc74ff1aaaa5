#!/usr/bin/env python3
"""Writes the golden openpi wire messages: msgpack with openpi_client.msgpack_numpy's array
encoding (bin-keyed maps, in this key order), produced with the real `msgpack` package.
Run: .venv/bin/pip install msgpack==1.1.0 numpy && .venv/bin/python make_golden.py"""
import functools
from pathlib import Path

import msgpack
import numpy as np


def pack_array(obj):  # as in openpi_client/msgpack_numpy.py (0.1.2)
    if isinstance(obj, (np.ndarray, np.generic)) and obj.dtype.kind in ("V", "O", "c"):
        raise ValueError(f"Unsupported dtype: {obj.dtype}")
    if isinstance(obj, np.ndarray):
        return {b"__ndarray__": True, b"data": obj.tobytes(), b"dtype": obj.dtype.str, b"shape": obj.shape}
    if isinstance(obj, np.generic):
        return {b"__npgeneric__": True, b"data": obj.item(), b"dtype": obj.dtype.str}
    return obj


packb = functools.partial(msgpack.packb, default=pack_array)
HERE = Path(__file__).parent
messages = {
    "metadata_empty": {},
    "request_libero": {
        "observation/image": np.arange(2 * 3 * 3, dtype=np.uint8).reshape(2, 3, 3),
        "observation/wrist_image": np.full((2, 3, 3), 7, dtype=np.uint8),
        "observation/state": np.array([0.5, -1.0, 2.25], dtype=np.float32),
        "prompt": "pick up the black cup",
    },
    "response_actions": {
        "actions": np.arange(6, dtype=np.float64).reshape(2, 3) / 4,
        "policy_timing": {"infer_ms": 12.5},
        "server_timing": {"infer_ms": 13.0, "prev_total_ms": 20.25},
    },
    "scalars": {"i": np.int64(-7), "f": np.float32(1.5), "b": np.bool_(True), "n": None, "t": (1, 2)},
    "dtypes": {
        "u8": np.array([0, 255], dtype=np.uint8),
        "i32": np.array([-1, 2**31 - 1], dtype=np.int32),
        "i64": np.array([[-(2**40)], [3]], dtype=np.int64),
        "f32": np.array([1.25], dtype=np.float32),
        "f64": np.array([], dtype=np.float64).reshape(0, 4),
        "bool": np.array([True, False, True]),
    },
}
for name, msg in messages.items():
    (HERE / f"{name}.msgpack").write_bytes(packb(msg))
