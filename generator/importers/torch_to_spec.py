#!/usr/bin/python3
"""Turn a PyTorch model (Linear/activation layers around one or more LSTMs) into an nmpcgen spec.

    from torch_to_spec import export_spec
    spec = export_spec(layers, inputs=..., outputs=..., network_inputs=..., input_scaling=..., output_scaling=...)

`layers` is the network in order: torch.nn.Linear, each optionally followed by one activation module
(ReLU, Tanh, Sigmoid, ELU, Softplus with beta 1, Hardsigmoid, Identity), and torch.nn.LSTM (any number of
layers, unidirectional, no projection). PyTorch's two LSTM bias vectors are summed into the spec's one;
its gate order is [input, forget, cell, output] and the output is the updated hidden state h(k).

Test vectors are computed with torch itself in float64 and embedded, so `nmpcgen generate` refuses the
spec if it ever computes something else than the framework did.

Run as a script it writes a spec with the paper's HCCI structure (5-16-16-32-LSTM(4)-32-16-4, ReLU,
2260 parameters) and untrained, seeded weights:  torch_to_spec.py --demo-hcci OUT.json
"""
import argparse
import json
import math
import sys

import torch

ACTIVATIONS = {
    torch.nn.ReLU: lambda m: "relu",
    torch.nn.Tanh: lambda m: "tanh",
    torch.nn.Sigmoid: lambda m: "sigmoid",
    torch.nn.Identity: lambda m: "linear",
    torch.nn.ELU: lambda m: {"type": "elu", "alpha": float(m.alpha)},
    # torch: relu6(x + 3) / 6 = clamp(x/6 + 1/2, 0, 1)
    torch.nn.Hardsigmoid: lambda m: {"type": "hard_sigmoid", "slope": 1.0 / 6.0, "offset": 0.5},
}


class ExportError(ValueError):
    pass


def _matrix(t):
    t = t.detach().double()
    return {"shape": list(t.shape), "data": t.tolist()}


def layers_to_spec(layers):
    """The spec's network.layers list for a sequence of torch modules."""
    out = []
    i = 0
    mods = list(layers)
    while i < len(mods):
        m = mods[i]
        if isinstance(m, torch.nn.Linear):
            act = "linear"
            if i + 1 < len(mods) and not isinstance(mods[i + 1], (torch.nn.Linear, torch.nn.LSTM)):
                a = mods[i + 1]
                if isinstance(a, torch.nn.Softplus):
                    if a.beta != 1:
                        raise ExportError(f"layer {i + 1}: Softplus with beta {a.beta} (only beta 1 is supported)")
                    act = "softplus"
                elif type(a) in ACTIVATIONS:
                    act = ACTIVATIONS[type(a)](a)
                else:
                    raise ExportError(f"layer {i + 1}: unsupported module {type(a).__name__}")
                i += 1
            bias = m.bias.detach().double().tolist() if m.bias is not None else [0.0] * m.out_features
            out.append({"type": "dense", "weights": _matrix(m.weight), "bias": bias, "activation": act})
        elif isinstance(m, torch.nn.LSTM):
            if m.bidirectional or getattr(m, "proj_size", 0):
                raise ExportError(f"layer {i}: bidirectional or projected LSTMs are not supported")
            for k in range(m.num_layers):
                w_ih = getattr(m, f"weight_ih_l{k}")
                w_hh = getattr(m, f"weight_hh_l{k}")
                b = torch.zeros(4 * m.hidden_size, dtype=torch.float64)
                if m.bias:
                    b = getattr(m, f"bias_ih_l{k}").detach().double() + getattr(m, f"bias_hh_l{k}").detach().double()
                out.append({
                    "type": "lstm", "units": m.hidden_size,
                    "gate_order": ["input", "forget", "cell", "output"],
                    "input_weights": _matrix(w_ih), "recurrent_weights": _matrix(w_hh),
                    "bias": b.tolist(), "output": "updated_hidden"})
        else:
            raise ExportError(f"layer {i}: unsupported module {type(m).__name__}")
        i += 1
    return out


def torch_forward(layers, v_norm, state=None):
    """Runs the modules over a sequence (T x nv, normalised, float64); returns (T x ny normalised, state).
    state: list of (h, c) per LSTM module, or None for zeros."""
    mods = [m.double() for m in layers]
    seq = v_norm.unsqueeze(1)  # T x batch 1 x nv
    states_out = []
    k = 0
    with torch.no_grad():
        for m in mods:
            if isinstance(m, torch.nn.LSTM):
                hc = None if state is None else state[k]
                seq, hc_new = m(seq, hc)
                states_out.append(hc_new)
                k += 1
            else:
                seq = m(seq)
    return seq.squeeze(1), states_out


def export_spec(layers, *, name, inputs, outputs, network_inputs, input_scaling, output_scaling,
                description="", precision="double", test_inputs=None, mpc=None, tolerance=1e-9):
    """A spec dict. inputs/outputs: [{"name","unit","range"}]; network_inputs: [{"source","signal"}];
    *_scaling: {"offset": [...], "scale": [...]}; test_inputs: T x nv physical network inputs (torch
    or numpy), whose outputs are computed here with torch and embedded as a test vector."""
    spec = {
        "format": "nmpcgen-spec", "version": 1, "name": name, "description": description,
        "precision": precision, "inputs": inputs, "outputs": outputs,
        "network": {"inputs": network_inputs, "input_scaling": input_scaling,
                    "output_scaling": output_scaling, "layers": layers_to_spec(layers)},
    }
    if test_inputs is not None:
        v = torch.as_tensor(test_inputs, dtype=torch.float64)
        off = torch.tensor(input_scaling["offset"], dtype=torch.float64)
        sc = torch.tensor(input_scaling["scale"], dtype=torch.float64)
        y_n, _ = torch_forward(layers, (v - off) / sc)
        y = torch.tensor(output_scaling["offset"], dtype=torch.float64) + torch.tensor(output_scaling["scale"], dtype=torch.float64) * y_n
        spec["test_vectors"] = [{"name": "torch_forward", "inputs": v.tolist(), "outputs": y.tolist(),
                                 "tolerance": tolerance}]
    if mpc is not None:
        spec["mpc"] = mpc
    return spec


def hcci_network(seed=0):
    """The paper's structure: 5-16-16-32-LSTM(4)-32-16-4 with ReLU and one LSTM bias (2260 parameters)."""
    torch.manual_seed(seed)
    lstm = torch.nn.LSTM(32, 4)
    with torch.no_grad():
        lstm.bias_hh_l0.zero_()
    lstm.bias_hh_l0.requires_grad_(False)
    return [torch.nn.Linear(5, 16), torch.nn.ReLU(), torch.nn.Linear(16, 16), torch.nn.ReLU(),
            torch.nn.Linear(16, 32), torch.nn.ReLU(), lstm,
            torch.nn.Linear(4, 32), torch.nn.ReLU(), torch.nn.Linear(32, 16), torch.nn.ReLU(),
            torch.nn.Linear(16, 4)]


HCCI_INPUTS = [
    {"name": "doi_fuel", "unit": "ms", "range": [0.0, 1.5]},
    {"name": "doi_water", "unit": "ms", "range": [0.0, 1.0]},
    {"name": "nvo", "unit": "CAD", "range": [150.0, 360.0]},
]
HCCI_OUTPUTS = [
    {"name": "imep", "unit": "bar", "range": [1.0, 6.0]},
    {"name": "ca50", "unit": "CAD aTDC", "range": [0.0, 17.0]},
    {"name": "nox", "unit": "ppm", "range": [0.0, 500.0]},
    {"name": "mprr", "unit": "bar/CAD", "range": [0.0, 15.0]},
]
HCCI_NETWORK_INPUTS = [
    {"source": "output", "signal": "imep"}, {"source": "output", "signal": "ca50"},
    {"source": "input", "signal": "doi_fuel"}, {"source": "input", "signal": "doi_water"},
    {"source": "input", "signal": "nvo"},
]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--demo-hcci", metavar="OUT", required=True, help="write the untrained HCCI-structure spec")
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args(argv)
    layers = hcci_network(a.seed)
    g = torch.Generator().manual_seed(a.seed + 1)
    T = 120
    v = torch.stack([3 + 1.5 * torch.rand(T, generator=g), 6 + 6 * torch.rand(T, generator=g),
                     0.4 + 1.0 * torch.rand(T, generator=g), torch.rand(T, generator=g),
                     160 + 100 * torch.rand(T, generator=g)], dim=1).double()
    spec = export_spec(
        layers, name="hcci",
        description="HCCI engine, the paper's network structure (5-16-16-32-LSTM(4)-32-16-4, ReLU, 2260 "
                    "parameters) with UNTRAINED seeded weights: a placeholder until examples/hcci trains it.",
        inputs=HCCI_INPUTS, outputs=HCCI_OUTPUTS, network_inputs=HCCI_NETWORK_INPUTS,
        input_scaling={"offset": [3.0, 7.0, 0.9, 0.5, 210.0], "scale": [1.2, 3.0, 0.3, 0.3, 30.0]},
        output_scaling={"offset": [3.0, 7.0, 120.0, 4.0], "scale": [1.2, 3.0, 80.0, 2.5]},
        test_inputs=v)
    with open(a.demo_hcci, "w") as f:
        json.dump(spec, f, indent=1)
        f.write("\n")
    n = sum(p.numel() for m in layers for p in m.parameters() if p.requires_grad)
    print(f"wrote {a.demo_hcci}: {n} trainable parameters")
    return 0


if __name__ == "__main__":
    sys.exit(main())
