#!/usr/bin/env python3
"""Checks the test vectors with an independent decoder (Python `msgpack`), as a client in another
language would: every .msgpack file must decode to the `value` in its .json description, float
data being little-endian f32 bins, and valid Weights must carry zlib.crc32 of their tensor data.

    pip install msgpack && python3 proto/tests/vectors/check.py
"""
import json
import math
import pathlib
import struct
import sys
import zlib

import msgpack

HERE = pathlib.Path(__file__).parent


def floats(b):
    assert len(b) % 4 == 0, "f32 data must be a whole number of floats"
    return list(struct.unpack(f"<{len(b) // 4}f", b))


def normalise(v):
    """Decoded msgpack -> the JSON description's form: bins become f32 lists."""
    if isinstance(v, dict):
        return {k: (floats(x) if k == "data" else normalise(x)) for k, x in v.items()}
    if isinstance(v, list):
        return [normalise(x) for x in v]
    return v


def same(a, b):
    if isinstance(a, dict):
        return isinstance(b, dict) and a.keys() == b.keys() and all(same(a[k], b[k]) for k in a)
    if isinstance(a, list):
        return isinstance(b, list) and len(a) == len(b) and all(same(x, y) for x, y in zip(a, b))
    if isinstance(a, float) and math.isnan(a):
        return b == "NaN"
    if isinstance(a, float) and math.isinf(a):
        return b == ("inf" if a > 0 else "-inf")
    return a == b


def main():
    failures = 0
    for desc_path in sorted(HERE.glob("*.json")):
        desc = json.loads(desc_path.read_text())
        raw = (HERE / desc["file"]).read_bytes()
        msg = msgpack.unpackb(raw, raw=False)
        ok = same(normalise(msg), desc["value"]) and len(raw) == desc["bytes"]
        if desc["message"] == "Weights" and desc["valid"]:
            crc = zlib.crc32(b"".join(t["data"] for t in msg["tensors"]))
            ok = ok and crc == msg["checksum"]
        print(f"{'ok ' if ok else 'BAD'} {desc['file']}: {desc['message']} (valid={desc['valid']})")
        failures += not ok
    sys.exit(1 if failures else 0)


if __name__ == "__main__":
    main()
