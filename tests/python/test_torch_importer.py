#!/usr/bin/python3
"""The torch importer: the paper's HCCI structure has exactly 2260 trainable parameters; an exported spec
is accepted by `nmpcgen check` (its embedded torch outputs reproduced); a spec whose weights were altered
after export is refused.   test_torch_importer.py NMPCGEN"""
import json
import os
import subprocess
import sys
import tempfile

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "..", "generator", "importers"))
import torch_to_spec  # noqa: E402

nmpcgen = sys.argv[1]
failures = []

layers = torch_to_spec.hcci_network(seed=3)
n = sum(p.numel() for m in layers for p in m.parameters() if p.requires_grad)
if n != 2260:
    failures.append(f"HCCI network has {n} trainable parameters, expected 2260")

with tempfile.TemporaryDirectory() as d:
    path = os.path.join(d, "hcci.json")
    subprocess.run([sys.executable, torch_to_spec.__file__, "--demo-hcci", path, "--seed", "3"], check=True,
                   stdout=subprocess.DEVNULL)
    r = subprocess.run([nmpcgen, "check", path], capture_output=True, text=True)
    if r.returncode != 0:
        failures.append("exported spec refused: " + r.stderr)
    spec = json.load(open(path))
    spec["network"]["layers"][3]["bias"][0] += 1e-3  # an LSTM bias changed after export
    json.dump(spec, open(path, "w"))
    r = subprocess.run([nmpcgen, "check", path], capture_output=True, text=True)
    if r.returncode != 1 or "test_vectors[0].outputs: the weights do not reproduce these outputs" not in r.stderr:
        failures.append("altered spec not refused as expected: " + r.stderr)

for f in failures:
    print("FAIL:", f)
print("torch importer:", "FAIL" if failures else "OK (2260 parameters, round trip through nmpcgen check)")
sys.exit(1 if failures else 0)
