#!/usr/bin/python3
"""The ONNX importer.   test_onnx_importer.py NMPCGEN

(a) PyTorch models exported with torch.onnx.export (the HCCI shape in double and float; two stacked LSTMs
    with every activation) give the same network as torch_to_spec.py (dense weights and biases equal, LSTM
    blocks equal after reordering ONNX's i-o-f-c to torch's i-f-c-o) and the same outputs (<= 1e-12).
(b) Hand-built graphs in the layouts tf2onnx and MATLAB write (MatMul with in x out weights + Add, Keras'
    gate order mapped to ONNX's, LSTM layout = 1; Gemm with transB, Reshape, HardSigmoid/Elu/Softplus)
    reproduce a numpy evaluation written here, independent of the importer's evaluator.
(c) Malformed models are refused with the node's name, exit code 1 and no output file.
Every produced spec passes `nmpcgen check` (its embedded test vector reproduced by the generator)."""
import json
import os
import subprocess
import sys
import tempfile

import numpy as np
import onnx
import torch
from onnx import TensorProto, helper, numpy_helper

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "..", "generator", "importers"))
import torch_to_spec  # noqa: E402
import onnx_to_spec  # noqa: E402

nmpcgen = sys.argv[1]
failures = []
tmp = tempfile.mkdtemp(prefix="test_onnx_importer-")


def fail(msg):
    failures.append(msg)


def run_importer(model, side, tag):
    """Writes model and side file, runs the importer as a script; (returncode, stderr, spec path)."""
    mp, sp, op = (os.path.join(tmp, f"{tag}.{e}") for e in ("onnx", "signals.json", "spec.json"))
    if isinstance(model, onnx.ModelProto):
        onnx.save(model, mp)
    else:
        mp = model
    json.dump(side, open(sp, "w"))
    r = subprocess.run([sys.executable, onnx_to_spec.__file__, mp, "--signals", sp, "-o", op],
                       capture_output=True, text=True)
    return r.returncode, r.stderr, op, mp


def check_with_nmpcgen(path, tag):
    r = subprocess.run([nmpcgen, "check", path], capture_output=True, text=True)
    if r.returncode != 0:
        fail(f"{tag}: nmpcgen check refused the spec: {r.stderr.strip()}")


def maxdiff(a, b):
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    if a.shape != b.shape:
        return float("inf")
    return float(np.max(np.abs(a - b))) if a.size else 0.0


# ----------------------------------------------------------------------------------------------- (a)
class Chain(torch.nn.Module):
    def __init__(self, mods):
        super().__init__()
        self.m = torch.nn.ModuleList(mods)

    def forward(self, x):
        for m in self.m:
            x = m(x)[0] if isinstance(m, torch.nn.LSTM) else m(x)
        return x


HCCI_SIDE = {
    "name": "hcci", "inputs": torch_to_spec.HCCI_INPUTS, "outputs": torch_to_spec.HCCI_OUTPUTS,
    "network_inputs": torch_to_spec.HCCI_NETWORK_INPUTS,
    "input_scaling": {"offset": [3.0, 7.0, 0.9, 0.5, 210.0], "scale": [1.2, 3.0, 0.3, 0.3, 30.0]},
    "output_scaling": {"offset": [3.0, 7.0, 120.0, 4.0], "scale": [1.2, 3.0, 80.0, 2.5]},
}

ONNX_TO_TORCH_GATES = [0, 2, 3, 1]  # torch's i, f, g, o blocks taken from ONNX's i, o, f, c


def torch_order(m, H):
    m = np.asarray(m, dtype=np.float64)
    return np.concatenate([m[k * H:(k + 1) * H] for k in ONNX_TO_TORCH_GATES])


def compare_torch(mods, side, tag, dtype, T=40, exact=True):
    mods_t = [m.to(dtype) for m in mods]
    path = os.path.join(tmp, f"{tag}.onnx")
    torch.onnx.export(Chain(mods_t), torch.zeros(T, 1, len(side["network_inputs"]), dtype=dtype), path,
                      input_names=["v"], output_names=["y"])
    rc, err, out, _ = run_importer(path, side, tag)
    if rc != 0:
        fail(f"{tag}: importer failed: {err.strip()}")
        return None
    spec_o = json.load(open(out))
    tv = spec_o["test_vectors"][0]
    # the torch importer's spec from the same modules and the same test inputs (torch_forward makes the
    # modules double in place, so the ONNX export above came first)
    spec_t = torch_to_spec.export_spec(
        mods_t, name=side["name"], inputs=side["inputs"], outputs=side["outputs"],
        network_inputs=side["network_inputs"], input_scaling=side["input_scaling"],
        output_scaling=side["output_scaling"], test_inputs=np.asarray(tv["inputs"]))
    lo, lt = spec_o["network"]["layers"], spec_t["network"]["layers"]
    if len(lo) != len(lt):
        fail(f"{tag}: {len(lo)} layers from ONNX, {len(lt)} from torch")
        return spec_o
    worst = 0.0
    for k, (a, b) in enumerate(zip(lo, lt)):
        if a["type"] != b["type"]:
            fail(f"{tag}: layer {k} is {a['type']} from ONNX, {b['type']} from torch")
            continue
        if a["type"] == "dense":
            worst = max(worst, maxdiff(a["weights"]["data"], b["weights"]["data"]), maxdiff(a["bias"], b["bias"]))
            if a["activation"] != b["activation"] and exact:
                fail(f"{tag}: layer {k} activation {a['activation']} from ONNX, {b['activation']} from torch")
        else:
            H = a["units"]
            if a["gate_order"] != ["input", "output", "forget", "cell"] or b["units"] != H:
                fail(f"{tag}: layer {k} gate order {a['gate_order']} / units")
            worst = max(worst, maxdiff(torch_order(a["input_weights"]["data"], H), b["input_weights"]["data"]),
                        maxdiff(torch_order(a["recurrent_weights"]["data"], H), b["recurrent_weights"]["data"]),
                        maxdiff(torch_order(a["bias"], H), b["bias"]))
    if worst > 1e-12:
        fail(f"{tag}: network parameters differ from the torch importer's by {worst:g}")
    d = maxdiff(tv["outputs"], spec_t["test_vectors"][0]["outputs"])
    if (d > 1e-12) if exact else (d > 1e-6):
        fail(f"{tag}: outputs differ from torch's by {d:g}")
    check_with_nmpcgen(out, tag)
    return spec_o


compare_torch(torch_to_spec.hcci_network(seed=3), HCCI_SIDE, "hcci_double", torch.float64)
compare_torch(torch_to_spec.hcci_network(seed=4), HCCI_SIDE, "hcci_float", torch.float32)

torch.manual_seed(5)
MINI_SIDE = {
    "name": "mini",
    "inputs": [{"name": "u1", "unit": "ms", "range": [0.0, 1.0]}, {"name": "u2", "unit": "ms", "range": [-1.0, 1.0]}],
    "outputs": [{"name": "y1", "unit": "bar", "range": [0.0, 2.0]}, {"name": "y2", "unit": "bar", "range": [-2.0, 2.0]}],
    "network_inputs": [{"source": "output", "signal": "y1"}, {"source": "input", "signal": "u1"},
                       {"source": "input", "signal": "u2"}],
    "input_scaling": {"offset": [1.0, 0.5, 0.0], "scale": [0.5, 0.3, 0.6]},
    "output_scaling": {"offset": [1.0, 0.0], "scale": [0.5, 1.5]},
}
every = [torch.nn.Linear(3, 6), torch.nn.Tanh(), torch.nn.Linear(6, 6), torch.nn.Sigmoid(),
         torch.nn.Linear(6, 6), torch.nn.ELU(0.5), torch.nn.Linear(6, 6), torch.nn.Softplus(),
         torch.nn.Linear(6, 6), torch.nn.ReLU(), torch.nn.Linear(6, 6), torch.nn.Identity(),
         torch.nn.LSTM(6, 5, num_layers=2), torch.nn.Linear(5, 2)]
compare_torch(every, MINI_SIDE, "every_activation_2lstm", torch.float64)
# Hardsigmoid: ONNX stores attributes in float32, so torch's slope 1/6 arrives as float32(1/6); the
# network is otherwise the same and its outputs agree to float32's rounding of the slope.
hs = [torch.nn.Linear(3, 6), torch.nn.Hardsigmoid(), torch.nn.LSTM(6, 4), torch.nn.Linear(4, 2)]
spec_hs = compare_torch(hs, MINI_SIDE, "hardsigmoid", torch.float64, exact=False)
if spec_hs is not None:
    act = spec_hs["network"]["layers"][0]["activation"]
    if act != {"type": "hard_sigmoid", "slope": float(np.float32(1 / 6)), "offset": 0.5}:
        fail(f"hardsigmoid: activation {act}")

# A batch-first LSTM: torch writes Transposes around the ONNX LSTM. torch_to_spec feeds (T, 1, NV), which
# a batch_first module misreads, so the reference here is torch's own forward pass on (1, T, NV).
torch.manual_seed(6)
bf = [torch.nn.Linear(3, 5), torch.nn.Tanh(), torch.nn.LSTM(5, 4, batch_first=True), torch.nn.Linear(4, 2)]
bf = [m.double() for m in bf]
bf_path = os.path.join(tmp, "batch_first.onnx")
torch.onnx.export(Chain(bf), torch.zeros(1, 20, 3, dtype=torch.float64), bf_path, input_names=["v"],
                  output_names=["y"])
if not any(n.op_type == "Transpose" for n in onnx.load(bf_path).graph.node):
    fail("batch_first: torch wrote no Transpose (the test no longer covers it)")
rc, err, out, _ = run_importer(bf_path, MINI_SIDE, "batch_first")
if rc != 0:
    fail(f"batch_first: importer failed: {err.strip()}")
else:
    tv = json.load(open(out))["test_vectors"][0]
    vn = (np.asarray(tv["inputs"]) - MINI_SIDE["input_scaling"]["offset"]) / MINI_SIDE["input_scaling"]["scale"]
    with torch.no_grad():
        yn = Chain(bf)(torch.as_tensor(vn)[None]).squeeze(0).numpy()
    y = np.asarray(MINI_SIDE["output_scaling"]["offset"]) + np.asarray(MINI_SIDE["output_scaling"]["scale"]) * yn
    d = maxdiff(tv["outputs"], y)
    if d > 1e-12:
        fail(f"batch_first: outputs differ from torch's by {d:g}")
    check_with_nmpcgen(out, "batch_first")

# ----------------------------------------------------------------------------------------------- (b)
rng = np.random.default_rng(11)


def init(name, a):
    return numpy_helper.from_array(np.asarray(a), name)


def sig(x):
    return 1.0 / (1.0 + np.exp(-x))


def lstm_ref(xs, Wi, Wr, b, H, order):
    """Reference LSTM over rows xs with blocks in `order` (a string of i, f, c, o)."""
    h, c, ys = np.zeros(H), np.zeros(H), []
    for x in xs:
        z = Wi @ x + Wr @ h + b
        blk = {g: z[k * H:(k + 1) * H] for k, g in enumerate(order)}
        c = sig(blk["f"]) * c + sig(blk["i"]) * np.tanh(blk["c"])
        h = sig(blk["o"]) * np.tanh(c)
        ys.append(h)
    return np.array(ys)


def keras_to_onnx(m, H):
    """Keras' i, f, c, o blocks -> ONNX's i, o, f, c (what tf2onnx does)."""
    return np.concatenate([m[k * H:(k + 1) * H] for k in (0, 3, 1, 2)])


def check_graph(model, side, ref_fn, tag):
    rc, err, out, _ = run_importer(model, side, tag)
    if rc != 0:
        fail(f"{tag}: importer failed: {err.strip()}")
        return
    spec = json.load(open(out))
    tv = spec["test_vectors"][0]
    v = np.asarray(tv["inputs"])
    vn = (v - side["input_scaling"]["offset"]) / side["input_scaling"]["scale"]
    y = np.asarray(side["output_scaling"]["offset"]) + np.asarray(side["output_scaling"]["scale"]) * ref_fn(vn)
    d = maxdiff(tv["outputs"], y)
    if d > 1e-12:
        fail(f"{tag}: outputs differ from the numpy reference by {d:g}")
    check_with_nmpcgen(out, tag)


# tf2onnx / Keras: batch-first [1, T, 3], MatMul (in x out) + Add, LSTM layout = 1 with Keras' gates
# mapped to ONNX's, separate input and recurrent biases, Squeeze of the direction axis.
T, H = 25, 4
W1, b1 = rng.normal(size=(3, 8)), rng.normal(size=8)
kWi, kWr = rng.normal(size=(4 * H, 8)) * 0.5, rng.normal(size=(4 * H, H)) * 0.5
kbi, kbr = rng.normal(size=4 * H), rng.normal(size=4 * H)
W2, b2 = rng.normal(size=(H, 2)), rng.normal(size=2)
tf_nodes = [
    helper.make_node("MatMul", ["v", "W1"], ["m1"], name="dense/MatMul"),
    helper.make_node("Add", ["m1", "b1"], ["a1"], name="dense/BiasAdd"),
    helper.make_node("Tanh", ["a1"], ["t1"], name="dense/Tanh"),
    helper.make_node("LSTM", ["t1", "W", "R", "B", "", "h0", "c0"], ["Y"], name="lstm/LSTM", hidden_size=H, layout=1),
    helper.make_node("Squeeze", ["Y", "sq_axes"], ["s"], name="lstm/Squeeze"),
    helper.make_node("MatMul", ["s", "W2"], ["m2"], name="dense_1/MatMul"),
    helper.make_node("Add", ["m2", "b2"], ["y"], name="dense_1/BiasAdd"),
]
tf_inits = [init("W1", W1), init("b1", b1), init("W", keras_to_onnx(kWi, H)[None]),
            init("R", keras_to_onnx(kWr, H)[None]),
            init("B", np.concatenate([keras_to_onnx(kbi, H), keras_to_onnx(kbr, H)])[None]),
            init("h0", np.zeros((1, 1, H))), init("c0", np.zeros((1, 1, H))), init("sq_axes", np.array([2], dtype=np.int64)),
            init("W2", W2), init("b2", b2)]


def make_model(nodes, inits, in_shape, out_shape, in_name="v", dim_param=None):
    vin = helper.make_tensor_value_info(in_name, TensorProto.DOUBLE, [dim_param] + in_shape[1:] if dim_param else in_shape)
    vout = helper.make_tensor_value_info("y", TensorProto.DOUBLE, out_shape)
    g = helper.make_graph(nodes, "g", [vin], [vout], initializer=inits)
    return helper.make_model(g, opset_imports=[helper.make_opsetid("", 14)])


tf_model = make_model(tf_nodes, tf_inits, [1, T, 3], [1, T, 2])
onnx.checker.check_model(tf_model)


def tf_ref(vn):
    a = np.tanh(vn @ W1 + b1)
    return lstm_ref(a, kWi, kWr, kbi + kbr, H, "ifco") @ W2 + b2


check_graph(tf_model, MINI_SIDE, tf_ref, "tf2onnx_layout")

# MATLAB-like: sequence-first [T, 1, 3], Gemm with transB = 1 (out x in) after a Reshape, HardSigmoid,
# LSTM layout 0 (ONNX gate order), Squeeze, Reshape, Gemm transB = 0 with alpha/beta, Elu, MatMul, Softplus.
G1, g1 = rng.normal(size=(6, 3)), rng.normal(size=6)
oWi, oWr, oB = rng.normal(size=(1, 4 * H, 6)) * 0.5, rng.normal(size=(1, 4 * H, H)) * 0.5, rng.normal(size=(1, 8 * H))
G2, g2 = rng.normal(size=(H, 5)), rng.normal(size=5)
M3, m3 = rng.normal(size=(5, 2)), rng.normal(size=(1, 2))
ml_nodes = [
    helper.make_node("Reshape", ["v", "shape2"], ["r0"], name="flatten_in"),
    helper.make_node("Gemm", ["r0", "G1", "g1"], ["f1"], name="fc_1", transB=1),
    helper.make_node("HardSigmoid", ["f1"], ["h1"], name="hsig", alpha=0.25, beta=0.5),
    helper.make_node("Reshape", ["h1", "shape3"], ["r1"], name="to_seq"),
    helper.make_node("LSTM", ["r1", "W", "R", "B"], ["Y", "Yh", "Yc"], name="lstm_1", hidden_size=H),
    helper.make_node("Squeeze", ["Y", "sq1"], ["s"], name="squeeze_dir"),
    helper.make_node("Reshape", ["s", "shape2b"], ["r2"], name="flatten_out"),
    helper.make_node("Gemm", ["r2", "G2", "g2"], ["f2"], name="fc_2", alpha=0.5, beta=2.0),
    helper.make_node("Elu", ["f2"], ["e2"], name="elu", alpha=0.5),
    helper.make_node("MatMul", ["e2", "M3"], ["f3"], name="fc_3/MatMul"),
    helper.make_node("Add", ["m3", "f3"], ["f3b"], name="fc_3/Add"),
    helper.make_node("Softplus", ["f3b"], ["y"], name="softplus"),
]
T2 = 30
ml_inits = [init("shape2", np.array([T2, 3], dtype=np.int64)), init("G1", G1), init("g1", g1),
            init("shape3", np.array([T2, 1, 6], dtype=np.int64)), init("W", oWi), init("R", oWr), init("B", oB),
            init("sq1", np.array([1], dtype=np.int64)), init("shape2b", np.array([T2, H], dtype=np.int64)),
            init("G2", G2), init("g2", g2), init("M3", M3), init("m3", m3)]
ml_model = make_model(ml_nodes, ml_inits, [T2, 1, 3], [T2, 2])
onnx.checker.check_model(ml_model)


def ml_ref(vn):
    a = np.clip(0.25 * (vn @ G1.T + g1) + 0.5, 0.0, 1.0)
    hs = lstm_ref(a, oWi[0], oWr[0], oB[0, :4 * H] + oB[0, 4 * H:], H, "iofc")
    s = 0.5 * (hs @ G2) + 2.0 * g2
    e = np.where(s > 0, s, 0.5 * (np.exp(s) - 1.0))
    return np.log1p(np.exp(e @ M3 + m3))


check_graph(ml_model, MINI_SIDE, ml_ref, "matlab_layout")

# The side file's fields in metadata_props: no --signals needed; a side file overrides single fields.
meta_model = make_model(tf_nodes, tf_inits, [1, T, 3], [1, T, 2])
helper.set_model_props(meta_model, {"nmpcgen_signals": json.dumps(MINI_SIDE)})
mp = os.path.join(tmp, "metadata.onnx")
onnx.save(meta_model, mp)
for tag, extra in (("metadata", []), ("metadata_override", ["--signals", os.path.join(tmp, "name.json")])):
    json.dump({"name": "renamed"}, open(os.path.join(tmp, "name.json"), "w"))
    op = os.path.join(tmp, f"{tag}.spec.json")
    r = subprocess.run([sys.executable, onnx_to_spec.__file__, mp, "-o", op] + extra, capture_output=True, text=True)
    if r.returncode != 0:
        fail(f"{tag}: importer failed: {r.stderr.strip()}")
        continue
    spec = json.load(open(op))
    if spec["name"] != ("mini" if tag == "metadata" else "renamed") or spec["inputs"] != MINI_SIDE["inputs"]:
        fail(f"{tag}: name {spec['name']}, inputs {spec['inputs']}")
    check_with_nmpcgen(op, tag)

# ----------------------------------------------------------------------------------------------- (c)


def refused(model, expected, tag, side=MINI_SIDE):
    rc, err, out, mp = run_importer(model, side, tag)
    want = f"onnx_to_spec: {mp}: {expected}\n"
    if rc != 1 or err != want:
        fail(f"{tag}: expected exit 1 and\n  {want!r}\ngot exit {rc} and\n  {err!r}")
    if os.path.exists(out):
        fail(f"{tag}: an output file was written")
    leftovers = [f for f in os.listdir(tmp) if f.startswith(".onnx_to_spec-")]
    if leftovers:
        fail(f"{tag}: temporary files left: {leftovers}")


def tf_variant(node_edit=None, inits=None, nodes=None, **kw):
    ns = [helper.make_node(n.op_type, list(n.input), list(n.output), name=n.name,
                           **{a.name: helper.get_attribute_value(a) for a in n.attribute}) for n in tf_nodes]
    if node_edit:
        ns = node_edit(ns)
    return make_model(nodes or ns, inits or tf_inits, [1, T, 3], [1, T, 2], **kw)


def replace_lstm(**attrs):
    def edit(ns):
        a = {"hidden_size": H, "layout": 1}
        a.update(attrs)
        ns[3] = helper.make_node("LSTM", list(ns[3].input), list(ns[3].output), name="lstm/LSTM", **a)
        return ns
    return edit


def insert_node(op, **attrs):
    def edit(ns):
        ns[2] = helper.make_node(op, ["a1"], ["t1"], name=f"dense/{op}", **attrs)
        return ns
    return edit


refused(tf_variant(insert_node("LeakyRelu")), 'node "dense/LeakyRelu" (LeakyRelu): unsupported operator LeakyRelu',
        "unsupported_op")
refused(tf_variant(insert_node("Cast", to=TensorProto.DOUBLE)), 'node "dense/Cast" (Cast): Cast is supported '
        "only in constant side computations, not on the network's data path", "const_op_on_data_path")
refused(tf_variant(insert_node("Transpose", perm=[0, 2, 1])), 'node "dense/Transpose" (Transpose): permutation '
        "[0, 2, 1] of a [1, 25, 8] tensor moves the feature axis or reorders the sequence; only axes of size 1 "
        "may move", "transpose_features")
refused(tf_variant(dim_param="T"), 'graph input "v": dimension "T" is not static (dynamic shapes are not '
        "supported; export with a fixed input shape)", "dynamic_shape")
bad_inits = [i if i.name != "W" else init("W", np.zeros((1, 4 * H, 7))) for i in tf_inits]
refused(tf_variant(inits=bad_inits), 'node "lstm/LSTM" (LSTM): W has shape [1, 16, 7], expected [1, 16, 8] '
        "(hidden_size 4, input width 8)", "mismatched_lstm_W")
bad_inits = [i if i.name != "W2" else init("W2", np.zeros((5, 2))) for i in tf_inits]
refused(tf_variant(inits=bad_inits), 'node "dense_1/MatMul" (MatMul): the weight has shape [5, 2], which does '
        "not fit an input of width 4", "mismatched_dense_W")
bad_inits = [i if i.name != "b1" else init("b1", np.zeros(7)) for i in tf_inits]
refused(tf_variant(inits=bad_inits), 'node "dense/BiasAdd" (Add): the bias has shape [7], expected [8]',
        "mismatched_bias")
refused(tf_variant(replace_lstm(direction="bidirectional")),
        'node "lstm/LSTM" (LSTM): direction "bidirectional" is not supported (only forward)', "bidirectional")
refused(tf_variant(replace_lstm(clip=3.0)),
        'node "lstm/LSTM" (LSTM): cell clipping (clip = 3.0) is not supported', "clip")
refused(tf_variant(replace_lstm(activations=["HardSigmoid", "Tanh", "Tanh"])),
        "node \"lstm/LSTM\" (LSTM): activations ['HardSigmoid', 'Tanh', 'Tanh'] are not supported (only the "
        "default Sigmoid, Tanh, Tanh)", "activations")


def peephole(ns):
    ns[3] = helper.make_node("LSTM", ["t1", "W", "R", "B", "", "h0", "c0", "P"], ["Y"], name="lstm/LSTM",
                             hidden_size=H, layout=1)
    return ns


refused(tf_variant(peephole, inits=tf_inits + [init("P", np.zeros((1, 3 * H)))]),
        'node "lstm/LSTM" (LSTM): peepholes (input P) are not supported', "peephole")
bad_inits = [i if i.name != "h0" else init("h0", np.ones((1, 1, H))) for i in tf_inits]
refused(tf_variant(inits=bad_inits),
        'node "lstm/LSTM" (LSTM): initial_h is not zero; the spec\'s LSTM state starts at zero', "initial_h")
refused(tf_model, 'graph input "v" has 3 features, but signals.network_inputs has 5', "side_mismatch",
        side=HCCI_SIDE)

for f in failures:
    print("FAIL:", f)
print("onnx importer:", "FAIL" if failures else
      "OK (torch.onnx.export = torch importer <= 1e-12; tf2onnx/MATLAB layouts = numpy; malformed refused)")
if not failures:
    import shutil
    shutil.rmtree(tmp)
sys.exit(1 if failures else 0)
