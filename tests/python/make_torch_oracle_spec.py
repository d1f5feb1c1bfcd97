#!/usr/bin/python3
"""Writes the torch-oracle test spec: a torch.nn model (Linear + 2-layer LSTM with both biases + Linear,
tanh/relu/elu/softplus) exported by generator/importers/torch_to_spec.py with torch's own float64 forward
pass over 150 steps embedded as its test vector."""
import os
import sys

import torch

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "..", "generator", "importers"))
from torch_to_spec import export_spec  # noqa: E402

torch.manual_seed(42)
layers = [torch.nn.Linear(4, 10), torch.nn.Tanh(), torch.nn.Linear(10, 8), torch.nn.ELU(alpha=0.8),
          torch.nn.LSTM(8, 5, num_layers=2),
          torch.nn.Linear(5, 12), torch.nn.Softplus(), torch.nn.Linear(12, 6), torch.nn.ReLU(),
          torch.nn.Linear(6, 3)]
g = torch.Generator().manual_seed(7)
T = 150
v = torch.randn(T, 4, generator=g, dtype=torch.float64) * torch.tensor([1.0, 0.3, 2.0, 5.0]) + torch.tensor([0.5, 1.0, -1.0, 20.0])
spec = export_spec(
    layers, name="torch_oracle", description="torch oracle test network",
    inputs=[{"name": "a", "unit": "1", "range": [-3, 3]}, {"name": "b", "unit": "1", "range": [-5, 5]},
            {"name": "c", "unit": "1", "range": [0, 40]}],
    outputs=[{"name": "p", "unit": "1", "range": [-9, 9]}, {"name": "q", "unit": "1", "range": [-9, 9]},
             {"name": "r", "unit": "1", "range": [-9, 9]}],
    network_inputs=[{"source": "input", "signal": "a"}, {"source": "output", "signal": "q"},
                    {"source": "input", "signal": "b"}, {"source": "input", "signal": "c"}],
    input_scaling={"offset": [0.5, 1.0, -1.0, 20.0], "scale": [1.0, 0.3, 2.0, 5.0]},
    output_scaling={"offset": [0.1, -0.2, 3.0], "scale": [2.0, 0.5, 4.0]},
    test_inputs=v, tolerance=1e-11)
import json  # noqa: E402
with open(sys.argv[1], "w") as f:
    json.dump(spec, f, indent=1)
