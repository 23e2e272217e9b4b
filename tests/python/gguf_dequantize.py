"""Reference dequantization for the Rust GGUF reader's block formats: gguf-py
(`gguf.quants.dequantize`, ggml's own Python package, numpy).

stdin: {"blocks": [{"type": GGML_TYPE_ID, "hex": BYTES_AS_HEX}, ...]}
stdout: {"values": [[f32 values of each entry], ...]}
"""
import json
import sys

import numpy as np
from gguf import GGMLQuantizationType
from gguf.quants import dequantize

req = json.load(sys.stdin)
out = []
for entry in req["blocks"]:
    data = np.frombuffer(bytes.fromhex(entry["hex"]), dtype=np.uint8)
    values = dequantize(data, GGMLQuantizationType(entry["type"]))
    out.append([float(v) for v in np.asarray(values, dtype=np.float32).ravel()])
json.dump({"values": out}, sys.stdout)
