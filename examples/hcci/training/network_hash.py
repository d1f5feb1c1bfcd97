"""Hash of a spec's network part: what a training run determines (signals, network, test vectors).

The closed loop (examples/hcci/closed_loop_core.cpp, network_hash()) computes the same hash from the
spec it runs, so a training report is recognised as its network's even after the spec's mpc section
changed. FNV-1a 64 over a walk of the JSON values that does not depend on number formatting: objects
with sorted keys, numbers as IEEE doubles (8 bytes, little endian), strings as UTF-8, each value
preceded by a type tag.
"""
import struct

NETWORK_KEYS = ("inputs", "outputs", "network", "test_vectors")


def _walk(v, out):
    if isinstance(v, dict):
        out.append(b"o")
        for k in sorted(v):
            out.append(b"k" + k.encode("utf-8") + b"\0")
            _walk(v[k], out)
        out.append(b"}")
    elif isinstance(v, list):
        out.append(b"a")
        for e in v:
            _walk(e, out)
        out.append(b"]")
    elif isinstance(v, bool):
        out.append(b"t" if v else b"f")
    elif isinstance(v, (int, float)):
        out.append(b"n" + struct.pack("<d", float(v)))
    elif isinstance(v, str):
        out.append(b"s" + v.encode("utf-8") + b"\0")
    elif v is None:
        out.append(b"z")
    else:
        raise TypeError(f"not a JSON value: {type(v)}")


def network_hash(spec):
    out = []
    _walk({k: spec[k] for k in NETWORK_KEYS if k in spec}, out)
    h = 1469598103934665603
    for c in b"".join(out):
        h ^= c
        h = (h * 1099511628211) & 0xFFFFFFFFFFFFFFFF
    return f"{h:016x}"


if __name__ == "__main__":
    import json
    import sys
    print(network_hash(json.load(open(sys.argv[1]))))
