#!/usr/bin/python3
"""Turn an ONNX model (dense layers around one or more LSTMs) into an nmpcgen spec.

    onnx_to_spec.py model.onnx [--signals signals.json] -o spec.json

The graph is read along its one data path, from its one input to its one output:
  dense layers   Gemm (transA 0, transB 0 or 1, alpha, beta) or MatMul with an `in x out` weight
                 initialiser, optionally followed by Add with a bias initialiser, then optionally one
                 activation: Relu, Tanh, Sigmoid, HardSigmoid (alpha, beta), Elu (alpha), Softplus;
  LSTM           the ONNX operator, forward direction, default activations, no peepholes (P), no clip,
                 no sequence_lens, zero (or absent) initial states, `layout` 0 or 1; its gate order
                 i-o-f-c is written as the spec's gate_order and its two bias halves are summed;
  plumbing       Identity, and Squeeze/Unsqueeze/Reshape/Flatten/Transpose that keep the feature axis
                 last and the sequence the same rows in the same order (batch 1: they move size-1 axes,
                 as the Transposes around a batch-first LSTM do).
Side computations of constants (Constant, Shape, Gather, Concat, Expand, ... as torch.onnx.export writes
them for the LSTM's zero initial state) are evaluated. Every shape must be static.

The side file (JSON; or the same object as a JSON string in the model's metadata_props
"nmpcgen_signals", whose fields the side file overrides) gives what the graph does not know: "name", "inputs", "outputs", "network_inputs",
"input_scaling", "output_scaling" (as torch_to_spec.export_spec takes them), and optionally
"description", "precision", "mpc", "tolerance" (default 1e-9) and "test_inputs" (rows of physical network
inputs, as many as the graph's sequence length; without it, seeded random rows inside the signals'
ranges are used).

The graph is evaluated here with numpy in float64 on the normalised test inputs (a small evaluator of
exactly the supported operators), and its outputs are embedded as the test vector "onnx_forward", so
`nmpcgen check` refuses the spec if the generator computes anything else than the graph does.

A model that cannot be imported is refused with a message naming the node, exit code 1, and no output.
"""
import argparse
import json
import os
import sys
import tempfile

import numpy as np
import onnx
from onnx import numpy_helper

ONNX_GATE_ORDER = ["input", "output", "forget", "cell"]  # ONNX's i, o, f, c


class ImportError_(ValueError):
    """A model or side file that cannot be imported; the message names the node or field."""


def _node_label(node):
    return f'node "{node.name}" ({node.op_type})' if node.name else f"unnamed {node.op_type} node"


def _attrs(node):
    return {a.name: onnx.helper.get_attribute_value(a) for a in node.attribute}


def _decode(v):
    return v.decode() if isinstance(v, bytes) else v


# ---------------------------------------------------------------------------------------------------
# The numpy evaluator: exactly the operators the importer accepts, in float64.

def _sigmoid(x):
    return np.where(x >= 0, 1.0 / (1.0 + np.exp(-np.abs(x))), np.exp(-np.abs(x)) / (1.0 + np.exp(-np.abs(x))))


def _softplus(x):
    return np.maximum(x, 0.0) + np.log1p(np.exp(-np.abs(x)))


def _axes(node, vals, a, idx=1):
    """The axes of Squeeze/Unsqueeze: attribute (opset < 13) or second input."""
    if "axes" in a:
        return [int(x) for x in a["axes"]]
    if len(node.input) > idx and node.input[idx]:
        return [int(x) for x in np.asarray(vals[node.input[idx]]).reshape(-1)]
    return None


def _lstm(node, a, x, W, R, B, h0, c0):
    layout = int(a.get("layout", 0))
    H = int(a["hidden_size"])
    if layout == 1:
        x = np.transpose(x, (1, 0, 2))  # -> seq, batch, in
        if h0 is not None:
            h0 = np.transpose(h0, (1, 0, 2))
        if c0 is not None:
            c0 = np.transpose(c0, (1, 0, 2))
    T, nb, _ = x.shape
    w, r = W[0], R[0]
    b = np.zeros(8 * H) if B is None else B[0]
    h = np.zeros((nb, H)) if h0 is None else h0[0].copy()
    c = np.zeros((nb, H)) if c0 is None else c0[0].copy()
    ys = []
    for t in range(T):
        z = x[t] @ w.T + h @ r.T + b[:4 * H] + b[4 * H:]
        i, o, f, g = (z[:, k * H:(k + 1) * H] for k in range(4))
        c = _sigmoid(f) * c + _sigmoid(i) * np.tanh(g)
        h = _sigmoid(o) * np.tanh(c)
        ys.append(h.copy())
    Y = np.stack(ys)[:, None, :, :]  # seq, dir, batch, H
    Yh, Yc = h[None], c[None]
    if layout == 1:
        Y = np.transpose(Y, (2, 0, 1, 3))
        Yh, Yc = np.transpose(Yh, (1, 0, 2)), np.transpose(Yc, (1, 0, 2))
    return [Y, Yh, Yc]


def _eval_node(node, vals):
    a = _attrs(node)
    ins = [vals[n] if n else None for n in node.input]
    op = node.op_type
    x = ins[0] if ins else None
    if op == "Constant":
        return [numpy_helper.to_array(a["value"])]
    if op == "Identity":
        return [x]
    if op == "Relu":
        return [np.where(x < 0, 0.0, x)]
    if op == "Tanh":
        return [np.tanh(x)]
    if op == "Sigmoid":
        return [_sigmoid(x)]
    if op == "HardSigmoid":
        return [np.clip(float(a.get("alpha", 0.2)) * x + float(a.get("beta", 0.5)), 0.0, 1.0)]
    if op == "Elu":
        return [np.where(x > 0, x, float(a.get("alpha", 1.0)) * np.expm1(np.minimum(x, 0.0)))]
    if op == "Softplus":
        return [_softplus(x)]
    if op == "MatMul":
        return [np.matmul(x, ins[1])]
    if op == "Add":
        return [x + ins[1]]
    if op == "Gemm":
        A = x.T if a.get("transA", 0) else x
        Bm = ins[1].T if a.get("transB", 0) else ins[1]
        y = float(a.get("alpha", 1.0)) * (A @ Bm)
        if len(ins) > 2 and ins[2] is not None:
            y = y + float(a.get("beta", 1.0)) * ins[2]
        return [y]
    if op == "LSTM":
        get = lambda k: ins[k] if len(ins) > k else None  # noqa: E731
        return _lstm(node, a, x, ins[1], ins[2], get(3), get(5), get(6))
    if op == "Shape":
        return [np.array(x.shape, dtype=np.int64)]
    if op == "Gather":
        return [np.take(x, ins[1].astype(np.int64), axis=int(a.get("axis", 0)))]
    if op == "Unsqueeze":
        y = x
        axes = sorted(ax % (x.ndim + len(_axes(node, vals, a))) for ax in _axes(node, vals, a))
        for ax in axes:
            y = np.expand_dims(y, ax)
        return [y]
    if op == "Squeeze":
        axes = _axes(node, vals, a)
        return [np.squeeze(x) if axes is None else np.squeeze(x, axis=tuple(axes))]
    if op == "Concat":
        return [np.concatenate([np.atleast_1d(i) for i in ins], axis=int(a["axis"]))]
    if op == "Expand":
        shape = [int(s) for s in ins[1]]
        return [x * np.ones(shape, dtype=x.dtype)]
    if op == "ConstantOfShape":
        v = numpy_helper.to_array(a["value"]).reshape(-1)[0] if "value" in a else 0.0
        return [np.full([int(s) for s in ins[0]], v)]
    if op == "Reshape":
        shape = [int(s) for s in ins[1]]
        shape = [x.shape[k] if s == 0 and not a.get("allowzero", 0) else s for k, s in enumerate(shape)]
        return [np.reshape(x, shape)]
    if op == "Flatten":
        ax = int(a.get("axis", 1)) % max(x.ndim, 1)
        return [np.reshape(x, (int(np.prod(x.shape[:ax])), -1))]
    if op == "Transpose":
        return [np.transpose(x, a.get("perm"))]
    if op == "Cast":
        return [x.astype(np.float64) if np.issubdtype(x.dtype, np.floating) else x]
    raise ImportError_(f"{_node_label(node)}: unsupported operator {op}")


def _float64(v):
    return v.astype(np.float64) if np.issubdtype(v.dtype, np.floating) else v


def evaluate(model, inputs, partial=False):
    """Runs the graph in float64. inputs: {name: array}; returns {tensor name: array} for every tensor.
    A node that numpy cannot evaluate (mismatched shapes) raises an error naming it; with partial, the
    evaluation stops there instead and (values so far, error message) is returned."""
    vals = {i.name: _float64(numpy_helper.to_array(i)) for i in model.graph.initializer}
    vals[""] = None
    for k, v in inputs.items():
        vals[k] = np.asarray(v, dtype=np.float64)
    for node in model.graph.node:
        try:
            outs = _eval_node(node, vals)
        except ImportError_:
            raise
        except Exception as e:  # noqa: BLE001 - numpy's shape errors on a malformed graph
            msg = f"{_node_label(node)}: cannot be evaluated: {e}"
            if partial:
                return vals, msg
            raise ImportError_(msg) from None
        for n, v in zip(node.output, outs):
            if n:
                vals[n] = _float64(np.asarray(v))
    return (vals, None) if partial else vals


# ---------------------------------------------------------------------------------------------------
# Reading the graph into the spec's network layers.

DATA_OPS = {"MatMul", "Add", "Gemm", "LSTM", "Relu", "Tanh", "Sigmoid", "HardSigmoid", "Elu", "Softplus",
            "Identity", "Squeeze", "Unsqueeze", "Reshape", "Flatten", "Transpose"}
CONST_OPS = {"Constant", "Shape", "Gather", "Unsqueeze", "Squeeze", "Concat", "Expand", "ConstantOfShape",
             "Reshape", "Flatten", "Cast", "Identity"}
RESHAPES = {"Squeeze", "Unsqueeze", "Reshape", "Flatten", "Identity", "Transpose"}
ACTIVATION_OPS = {"Relu", "Tanh", "Sigmoid", "HardSigmoid", "Elu", "Softplus"}


def _activation(node):
    a = _attrs(node)
    op = node.op_type
    if op == "Relu":
        return "relu"
    if op == "Tanh":
        return "tanh"
    if op == "Sigmoid":
        return "sigmoid"
    if op == "Softplus":
        return "softplus"
    if op == "Elu":
        return {"type": "elu", "alpha": float(a.get("alpha", 1.0))}
    return {"type": "hard_sigmoid", "slope": float(a.get("alpha", 0.2)), "offset": float(a.get("beta", 0.5))}


def _static_shape(vi, what):
    t = vi.type.tensor_type
    if not t.HasField("shape"):
        raise ImportError_(f'{what} "{vi.name}": no shape (dynamic shapes are not supported)')
    dims = []
    for d in t.shape.dim:
        if not d.HasField("dim_value"):
            raise ImportError_(f'{what} "{vi.name}": dimension "{d.dim_param or "?"}" is not static '
                               f"(dynamic shapes are not supported; export with a fixed input shape)")
        dims.append(int(d.dim_value))
    return dims


def _load(model_or_path):
    if isinstance(model_or_path, onnx.ModelProto):
        return model_or_path
    try:
        return onnx.load(model_or_path)
    except Exception as e:  # noqa: BLE001 - protobuf raises several kinds
        raise ImportError_(f'cannot read ONNX model "{model_or_path}": {e}') from None


def read_network(model):
    """(layers, graph input name, its static shape, graph output name) of an ONNX model."""
    g = model.graph
    inits = {i.name for i in g.initializer}
    graph_inputs = [i for i in g.input if i.name not in inits]
    if len(graph_inputs) != 1:
        raise ImportError_(f"the graph has {len(graph_inputs)} inputs besides its initialisers "
                           f"({', '.join(i.name for i in graph_inputs)}); expected one, the network input")
    if len(g.output) != 1:
        raise ImportError_(f"the graph has {len(g.output)} outputs ({', '.join(o.name for o in g.output)}); "
                           f"expected one, the network output")
    gin, gout = graph_inputs[0], g.output[0].name
    shape = _static_shape(gin, "graph input")
    _static_shape(g.output[0], "graph output")
    if len(shape) < 1 or any(s < 1 for s in shape):
        raise ImportError_(f'graph input "{gin.name}": shape {shape} is not a sequence of vectors')

    for node in g.node:
        if node.op_type not in DATA_OPS | CONST_OPS:
            raise ImportError_(f"{_node_label(node)}: unsupported operator {node.op_type}")

    # Which tensors depend on the input's values (Shape reads only the static shape).
    data = {gin.name}
    for node in g.node:
        if node.op_type != "Shape" and any(n in data for n in node.input if n):
            data.update(n for n in node.output if n)
    # Constants and shapes: evaluate the graph once on zeros of the static shape. If a node cannot be
    # evaluated, the walk below names what is wrong with it (or reports numpy's reason) when it gets there.
    vals, eval_error = evaluate(model, {gin.name: np.zeros(shape)}, partial=True)

    def value(n):
        if n not in vals:
            raise ImportError_(eval_error or f'tensor "{n}" is not produced by any node nor an initialiser')
        return vals[n]

    consumers = {}
    for node in g.node:
        for n in node.input:
            if n in data:
                consumers.setdefault(n, []).append(node)

    def const(node, k, what):
        n = node.input[k] if len(node.input) > k else ""
        if not n:
            return None
        if n in data:
            raise ImportError_(f"{_node_label(node)}: its {what} (input {k}, \"{n}\") depends on the network "
                               f"input; it must be a constant")
        return value(n)

    def next_node(t):
        cs = [c for c in consumers.get(t, []) if c.op_type != "Shape"]
        if t == gout:
            if cs:
                raise ImportError_(f'{_node_label(cs[0])}: reads the graph output "{t}"; the data path must '
                                   f"be one chain")
            return None
        if len(cs) != 1:
            raise ImportError_(f'tensor "{t}" is read by {len(cs)} nodes '
                               f"({', '.join(_node_label(c) for c in cs) or 'none'}); the data path from the "
                               f"graph input to the graph output must be one chain")
        return cs[0]

    layers = []
    t = gin.name
    width = shape[-1]
    rows = int(np.prod(shape[:-1])) if len(shape) > 1 else 1
    last_dense_open = False  # the last layer is a dense one that has no activation yet
    node = next_node(t)
    while node is not None:
        op = node.op_type
        a = _attrs(node)
        if op not in DATA_OPS:
            raise ImportError_(f"{_node_label(node)}: {op} is supported only in constant side computations, "
                               f"not on the network's data path")
        data_in = [k for k, n in enumerate(node.input) if n in data]
        if data_in != [0] and not (op == "Add" and data_in in ([0], [1])):
            raise ImportError_(f"{_node_label(node)}: the network data must be its first input, and its only "
                               f"input that depends on the network input")
        out = node.output[0]
        if op in ("MatMul", "Gemm"):
            if op == "Gemm":
                if a.get("transA", 0):
                    raise ImportError_(f"{_node_label(node)}: transA = 1 is not supported")
                w = const(node, 1, "weight")
                if w is None or w.ndim != 2:
                    raise ImportError_(f"{_node_label(node)}: the weight must be a 2-D initialiser")
                W = float(a.get("alpha", 1.0)) * (w if a.get("transB", 0) else w.T)  # out x in
                c = const(node, 2, "bias")
                if c is not None and c.size not in (1, W.shape[0]):
                    raise ImportError_(f"{_node_label(node)}: bias C has shape {list(c.shape)}, expected "
                                       f"[{W.shape[0]}]")
                b = (np.zeros(W.shape[0]) if c is None
                     else float(a.get("beta", 1.0)) * np.broadcast_to(c.reshape(-1), (W.shape[0],)))
                if value(t).ndim != 2:
                    raise ImportError_(f"{_node_label(node)}: Gemm reads a {value(t).ndim}-D tensor")
            else:
                w = const(node, 1, "weight")
                if w.ndim != 2:
                    raise ImportError_(f"{_node_label(node)}: the weight has shape {list(w.shape)}; a 2-D "
                                       f"in x out matrix is expected")
                W, b = w.T, np.zeros(w.shape[1])
            if W.shape[1] != width:
                raise ImportError_(f"{_node_label(node)}: the weight has shape {list(w.shape)}, which does not "
                                   f"fit an input of width {width}")
            layers.append({"type": "dense", "weights": W, "bias": b, "activation": "linear"})
            width = W.shape[0]
            last_dense_open = True
            nxt = next_node(out)
            if op == "MatMul" and nxt is not None and nxt.op_type == "Add":
                other = 1 - [k for k, n in enumerate(nxt.input) if n in data][0]
                c = const(nxt, other, "bias")
                if c is None or c.ndim == 0 or any(s != 1 for s in c.shape[:-1]) or c.shape[-1] != width:
                    raise ImportError_(f"{_node_label(nxt)}: the bias has shape "
                                       f"{None if c is None else list(c.shape)}, expected [{width}]")
                layers[-1]["bias"] = c.reshape(-1).copy()
                out = nxt.output[0]
                nxt = next_node(out)
            value(out)
            t = out
            node = nxt
            continue
        if op == "Add":
            raise ImportError_(f"{_node_label(node)}: an Add must follow a MatMul (as its bias)")
        if op in ACTIVATION_OPS:
            if not last_dense_open:
                raise ImportError_(f"{_node_label(node)}: an activation must directly follow a dense layer "
                                   f"(MatMul/Gemm, with its Add), and only one")
            layers[-1]["activation"] = _activation(node)
            last_dense_open = False
        elif op in RESHAPES:
            s_in, s_out = value(t).shape, value(out).shape
            if op == "Transpose":
                perm = list(a.get("perm", range(len(s_in) - 1, -1, -1)))
                moved = [p for p in perm if s_in[p] != 1]
                if not perm or perm[-1] != len(s_in) - 1 or moved != sorted(moved):
                    raise ImportError_(f"{_node_label(node)}: permutation {perm} of a {list(s_in)} tensor moves "
                                       f"the feature axis or reorders the sequence; only axes of size 1 may move")
            if not s_out or s_out[-1] != width or int(np.prod(s_out[:-1])) != rows:
                raise ImportError_(f"{_node_label(node)}: reshapes {list(s_in)} to {list(s_out)}; only axes of "
                                   f"size 1 may change (the feature axis and the sequence must stay)")
        elif op == "LSTM":
            layers.append(_lstm_layer(node, a, value, t, const, width, consumers, data))
            width = layers[-1]["units"]
            last_dense_open = False
        value(out)
        t = out
        node = next_node(out)
    if t != gout:
        raise ImportError_(f'the data path ends at "{t}", not at the graph output "{gout}"')
    if not any(la["type"] == "lstm" for la in layers):
        raise ImportError_("the graph has no LSTM node; the spec needs at least one (its state is the model's)")
    return layers, gin.name, shape, gout


def _lstm_layer(node, a, value, t, const, width, consumers, data):
    lab = _node_label(node)
    direction = _decode(a.get("direction", b"forward"))
    if direction != "forward":
        raise ImportError_(f"{lab}: direction \"{direction}\" is not supported (only forward)")
    if "clip" in a:
        raise ImportError_(f"{lab}: cell clipping (clip = {a['clip']}) is not supported")
    if a.get("input_forget", 0):
        raise ImportError_(f"{lab}: input_forget = 1 (coupled gates) is not supported")
    acts = [_decode(s) for s in a.get("activations", [])]
    if acts and [s.lower() for s in acts] != ["sigmoid", "tanh", "tanh"]:
        raise ImportError_(f"{lab}: activations {acts} are not supported (only the default Sigmoid, Tanh, Tanh)")
    if "activation_alpha" in a or "activation_beta" in a:
        raise ImportError_(f"{lab}: activation_alpha/activation_beta are not supported")
    if len(node.input) > 7 and node.input[7]:
        raise ImportError_(f"{lab}: peepholes (input P) are not supported")
    if len(node.input) > 4 and node.input[4]:
        raise ImportError_(f"{lab}: sequence_lens is not supported (every sequence is the whole input)")
    layout = int(a.get("layout", 0))
    if layout not in (0, 1):
        raise ImportError_(f"{lab}: layout {layout} is not 0 or 1")
    H = int(a.get("hidden_size", 0))
    W, R, B = const(node, 1, "W"), const(node, 2, "R"), const(node, 3, "B")
    if H < 1:
        raise ImportError_(f"{lab}: hidden_size is missing")
    if W is None or list(W.shape) != [1, 4 * H, width]:
        raise ImportError_(f"{lab}: W has shape {None if W is None else list(W.shape)}, expected "
                           f"[1, {4 * H}, {width}] (hidden_size {H}, input width {width})")
    if R is None or list(R.shape) != [1, 4 * H, H]:
        raise ImportError_(f"{lab}: R has shape {None if R is None else list(R.shape)}, expected [1, {4 * H}, {H}]")
    if B is not None and list(B.shape) != [1, 8 * H]:
        raise ImportError_(f"{lab}: B has shape {list(B.shape)}, expected [1, {8 * H}]")
    x = value(t)
    if x.ndim != 3 or x.shape[1 - layout] != 1:
        raise ImportError_(f"{lab}: reads a tensor of shape {list(x.shape)}; expected "
                           f"{'[seq, 1, in]' if layout == 0 else '[1, seq, in]'} (layout {layout}, batch 1)")
    for k, what in ((5, "initial_h"), (6, "initial_c")):
        s = const(node, k, what)
        if s is not None and np.any(s != 0):
            raise ImportError_(f"{lab}: {what} is not zero; the spec's LSTM state starts at zero")
    for k, what in ((1, "Y_h"), (2, "Y_c")):
        if len(node.output) > k and node.output[k] and [c for c in consumers.get(node.output[k], [])]:
            raise ImportError_(f"{lab}: its output {what} is used; only the sequence output Y is supported")
    b = np.zeros(8 * H) if B is None else B[0]
    return {"type": "lstm", "units": H, "gate_order": list(ONNX_GATE_ORDER),
            "input_weights": W[0].copy(), "recurrent_weights": R[0].copy(),
            "bias": b[:4 * H] + b[4 * H:], "output": "updated_hidden"}


def vals_width(la):
    return la["weights"].shape[0] if la["type"] == "dense" else la["units"]


def _matrix(m):
    return {"shape": list(m.shape), "data": np.asarray(m, dtype=np.float64).tolist()}


def _layer_json(la):
    if la["type"] == "dense":
        return {"type": "dense", "weights": _matrix(la["weights"]), "bias": [float(x) for x in la["bias"]],
                "activation": la["activation"]}
    return {"type": "lstm", "units": la["units"], "gate_order": la["gate_order"],
            "input_weights": _matrix(la["input_weights"]), "recurrent_weights": _matrix(la["recurrent_weights"]),
            "bias": [float(x) for x in la["bias"]], "output": la["output"]}


# ---------------------------------------------------------------------------------------------------

SIDE_REQUIRED = ["name", "inputs", "outputs", "network_inputs", "input_scaling", "output_scaling"]
SIDE_OPTIONAL = ["description", "precision", "mpc", "tolerance", "test_inputs", "seed"]


def _check_side(side):
    """What the importer itself reads from the side file (nmpcgen check validates the rest)."""
    for k in ("inputs", "outputs", "network_inputs"):
        if not isinstance(side[k], list) or not side[k] or not all(isinstance(e, dict) for e in side[k]):
            raise ImportError_(f'signals: "{k}" must be a non-empty list of objects')
    for k, n in (("input_scaling", len(side["network_inputs"])), ("output_scaling", len(side["outputs"]))):
        sc = side[k]
        for f in ("offset", "scale"):
            v = sc.get(f) if isinstance(sc, dict) else None
            if not isinstance(v, list) or len(v) != n or not all(
                    isinstance(x, (int, float)) and not isinstance(x, bool) for x in v):
                raise ImportError_(f'signals: "{k}.{f}" must be a list of {n} numbers')
        if any(x <= 0 for x in sc["scale"]):
            raise ImportError_(f'signals: "{k}.scale" must be positive')


def _default_test_inputs(side, rows, seed):
    ranges = {s["name"]: s["range"] for s in side["inputs"] + side["outputs"]
              if isinstance(s, dict) and "name" in s and "range" in s}
    rng = np.random.default_rng(seed)
    cols = []
    for k, ni in enumerate(side["network_inputs"]):
        r = ranges.get(ni.get("signal"))
        if r is None:
            raise ImportError_(f"signals: network_inputs[{k}]: no signal \"{ni.get('signal')}\" with a range "
                               f"(needed for the test inputs; or give test_inputs)")
        cols.append(r[0] + (r[1] - r[0]) * rng.random(rows))
    return np.stack(cols, axis=1)


METADATA_KEY = "nmpcgen_signals"


def _metadata_side(model):
    """The side-file fields the model carries in metadata_props["nmpcgen_signals"] (a JSON object), or {}."""
    for p in model.metadata_props:
        if p.key == METADATA_KEY:
            try:
                side = json.loads(p.value)
            except ValueError as e:
                raise ImportError_(f'metadata_props "{METADATA_KEY}": not valid JSON: {e}') from None
            if not isinstance(side, dict):
                raise ImportError_(f'metadata_props "{METADATA_KEY}": not a JSON object')
            return side
    return {}


def onnx_to_spec(model_or_path, side=None):
    """A spec dict from an ONNX model (path or ModelProto) and the side file's dict. Fields missing from
    the side file are taken from the model's metadata_props "nmpcgen_signals" when present."""
    model = _load(model_or_path)
    side = {**_metadata_side(model), **(side or {})}
    if not side:
        raise ImportError_(f'no signals: give a side file (--signals SIGNALS.json) or metadata_props '
                           f'"{METADATA_KEY}" in the model')
    for k in SIDE_REQUIRED:
        if k not in side:
            raise ImportError_(f'signals: "{k}" is missing')
    for k in side:
        if k not in SIDE_REQUIRED + SIDE_OPTIONAL:
            raise ImportError_(f'signals: unknown field "{k}"')
    _check_side(side)
    layers, gin, shape, gout = read_network(model)
    nv = len(side["network_inputs"])
    if shape[-1] != nv:
        raise ImportError_(f'graph input "{gin}" has {shape[-1]} features, but signals.network_inputs has {nv}')
    ny = len(side["outputs"])
    if layers[-1]["type"] == "dense" and layers[-1]["weights"].shape[0] != ny or \
            layers[-1]["type"] == "lstm" and layers[-1]["units"] != ny:
        raise ImportError_(f'graph output "{gout}" has {vals_width(layers[-1])} features, but signals.outputs has {ny}')
    rows = int(np.prod(shape[:-1])) if len(shape) > 1 else 1
    if "test_inputs" in side:
        v = np.asarray(side["test_inputs"], dtype=np.float64)
        if v.ndim != 2 or v.shape != (rows, nv):
            raise ImportError_(f"signals: test_inputs has shape {list(v.shape)}, expected [{rows}, {nv}] (the "
                               f"graph's sequence length by the network inputs)")
    else:
        v = _default_test_inputs(side, rows, int(side.get("seed", 0)))
    off = np.asarray(side["input_scaling"]["offset"], dtype=np.float64)
    sc = np.asarray(side["input_scaling"]["scale"], dtype=np.float64)
    y_n = evaluate(model, {gin: ((v - off) / sc).reshape(shape)})[gout]
    y_n = y_n.reshape(rows, -1)
    y = (np.asarray(side["output_scaling"]["offset"], dtype=np.float64)
         + np.asarray(side["output_scaling"]["scale"], dtype=np.float64) * y_n)
    spec = {
        "format": "nmpcgen-spec", "version": 1, "name": side["name"], "description": side.get("description", ""),
        "precision": side.get("precision", "double"), "inputs": side["inputs"], "outputs": side["outputs"],
        "network": {"inputs": side["network_inputs"], "input_scaling": side["input_scaling"],
                    "output_scaling": side["output_scaling"], "layers": [_layer_json(la) for la in layers]},
        "test_vectors": [{"name": "onnx_forward", "inputs": v.tolist(), "outputs": y.tolist(),
                          "tolerance": side.get("tolerance", 1e-9)}],
    }
    if "mpc" in side:
        spec["mpc"] = side["mpc"]
    return spec


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("model", help="the ONNX model")
    ap.add_argument("--signals", metavar="SIGNALS.json",
                    help="side file: name, signals, network inputs, scaling (see above); its fields "
                         "override those of the model's metadata_props \"nmpcgen_signals\"")
    ap.add_argument("-o", "--output", required=True, metavar="SPEC.json", help="the spec to write")
    a = ap.parse_args(argv)
    try:
        side = {}
        if a.signals is not None:
            try:
                with open(a.signals) as f:
                    side = json.load(f)
            except (OSError, ValueError) as e:
                raise ImportError_(f'cannot read signals file "{a.signals}": {e}') from None
            if not isinstance(side, dict):
                raise ImportError_(f'signals file "{a.signals}": not a JSON object')
        spec = onnx_to_spec(a.model, side)
    except ImportError_ as e:
        print(f"onnx_to_spec: {a.model}: {e}", file=sys.stderr)
        return 1
    # Write beside the target and rename, so a failure leaves no partial file.
    d = os.path.dirname(os.path.abspath(a.output))
    try:
        fd, tmp = tempfile.mkstemp(prefix=".onnx_to_spec-", suffix=".json", dir=d)
    except OSError as e:
        print(f'onnx_to_spec: cannot write "{a.output}": {e.strerror}', file=sys.stderr)
        return 1
    try:
        with os.fdopen(fd, "w") as f:
            json.dump(spec, f, indent=1)
            f.write("\n")
        os.replace(tmp, a.output)
    except BaseException:
        os.unlink(tmp)
        raise
    print(f"wrote {a.output}: {len(spec['network']['layers'])} layers, "
          f"{len(spec['test_vectors'][0]['inputs'])} test rows")
    return 0


if __name__ == "__main__":
    sys.exit(main())
