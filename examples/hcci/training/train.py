#!/usr/bin/python3
"""Train the paper's HCCI network on a cycle-resolved CSV and export it as an nmpcgen spec.

    /usr/bin/python3 train.py --data FILE.csv --out SPEC.json [--epochs N] [--seed S]
                              [--report REPORT.json] [--max-minutes M] [--nmpcgen PATH]

Network (Gordon et al. 2023, 2260 parameters): 5-16-16-32-LSTM(4)-32-16-4, ReLU, one LSTM bias.
Input of cycle k: [imep(k-1), ca50(k-1), doi_fuel(k), doi_water(k), nvo(k)]; output: [imep, ca50, nox,
mprr](k). Recipe after the authors' public MATLAB script, adapted to PyTorch (README.md explains each
choice): z-score from the training part, chronological 85/15 split, stateful truncated BPTT with the
LSTM state detached and carried from chunk to chunk, Adam, per-tensor gradient clipping at 1, the
learning rate halved in steps, the best-validation network kept.

CSV interface (one row per consecutive cycle; extra columns are ignored): doi_fuel_ms, doi_water_ms,
nvo_cad, imep_bar, ca50_cad_atdc, nox_ppm, mprr_bar_per_cad; optional flag_supervisor, flag_misfire
(only used to report errors on unflagged cycles).
"""
import argparse
import copy
import hashlib
import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import torch

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parents[2] / "generator" / "importers"))
sys.path.insert(0, str(HERE))
from torch_to_spec import (HCCI_INPUTS, HCCI_NETWORK_INPUTS, HCCI_OUTPUTS,  # noqa: E402
                           export_spec, hcci_network)
from mpc_section import hcci_mpc_section  # noqa: E402
from network_hash import network_hash  # noqa: E402

N_PARAMS = 2260
INPUT_COLUMNS = ["doi_fuel_ms", "doi_water_ms", "nvo_cad"]              # spec inputs, in order
OUTPUT_COLUMNS = ["imep_bar", "ca50_cad_atdc", "nox_ppm", "mprr_bar_per_cad"]  # spec outputs, in order
OUTPUT_NAMES = [o["name"] for o in HCCI_OUTPUTS]
OUTPUT_UNITS = [o["unit"] for o in HCCI_OUTPUTS]
TRAIN_FRACTION = 0.85
# Table 1 of the paper (RMSE, normalised RMSE in %): training, validation.
PAPER_TABLE1 = {
    "imep": {"training": [0.074, 2.7], "validation": [0.077, 2.8]},
    "ca50": {"training": [1.5, 3.4], "validation": [1.6, 3.6]},
    "nox": {"training": [18.0, 4.2], "validation": [16.0, 3.8]},
    "mprr": {"training": [1.6, 4.4], "validation": [1.7, 4.7]},
}


# ---------------------------------------------------------------- data

def load_csv(path):
    """Columns of the CSV as float arrays (by header name)."""
    with open(path) as f:
        header = f.readline().strip().split(",")
    missing = [c for c in INPUT_COLUMNS + OUTPUT_COLUMNS if c not in header]
    if missing:
        raise SystemExit(f"{path}: missing column(s) {', '.join(missing)} (header: {','.join(header)})")
    raw = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    cols = {name: raw[:, i] for i, name in enumerate(header)}
    if "cycle" in cols and np.any(np.diff(cols["cycle"]) != 1):
        # the recurrent state is carried across rows: a gap would silently join unrelated cycles
        raise SystemExit(f"{path}: the cycle column is not consecutive; give one contiguous record per file")
    if not np.all(np.isfinite(raw)):
        raise SystemExit(f"{path}: non-finite values")
    return cols


def build_dataset(cols):
    """Rows j = 0..N-2 belong to cycle k = j+1: V = network inputs (physical), Y = outputs (physical)."""
    y = np.stack([cols[c] for c in OUTPUT_COLUMNS], axis=1)
    u = np.stack([cols[c] for c in INPUT_COLUMNS], axis=1)
    V = np.concatenate([y[:-1, 0:2], u[1:]], axis=1)  # [imep(k-1), ca50(k-1), doi_fuel(k), doi_water(k), nvo(k)]
    Y = y[1:]
    n = len(cols[OUTPUT_COLUMNS[0]])
    flagged = np.zeros(n, dtype=bool)
    for c in ("flag_supervisor", "flag_misfire"):
        if c in cols:
            flagged |= cols[c] != 0
    return V, Y, flagged[1:]


# ---------------------------------------------------------------- model

class HcciNet(torch.nn.Module):
    """hcci_network()'s layers, run as pre-FC stack -> nn.LSTM -> post-FC stack.

    The dense stacks are applied to a whole (time x batch x features) chunk at once; only the LSTM
    recurs, inside nn.LSTM's native loop. That is what makes an epoch take a fraction of a second."""

    def __init__(self, seed):
        super().__init__()
        layers = hcci_network(seed)  # bias_hh is frozen at zero: one LSTM bias, 2260 parameters
        self.pre = torch.nn.Sequential(*layers[:6])
        self.lstm = layers[6]
        self.post = torch.nn.Sequential(*layers[7:])
        self.export_layers = layers  # plain list (not registered twice): the order export_spec needs

    def forward(self, v, hc=None):
        h, hc = self.lstm(self.pre(v), hc)
        return self.post(h), hc


def trainable_parameters(model):
    return [p for p in model.parameters() if p.requires_grad]


# ---------------------------------------------------------------- metrics

def rmse(a, b, mask=None):
    e = (a - b) ** 2
    if mask is not None:
        e = e[mask]
    return np.sqrt(e.mean(axis=0))


def predict(model, Vn):
    """One step ahead over the whole sequence in float64 from zero state (the state is carried over
    every cycle, the fed-back inputs are the measured outputs: teacher forcing)."""
    m = copy.deepcopy(model).double()
    with torch.no_grad():
        y, _ = m(torch.as_tensor(Vn, dtype=torch.float64).unsqueeze(1))
    return y.squeeze(1).numpy()


def table1(Y, P, flagged, n_tr, y_range, y_std, floor=None):
    """Per output and part: RMSE and RMSE normalised by the data range (max-min, the paper's apparent
    choice) and by the training standard deviation (the z-score scale)."""
    parts = {"training": slice(0, n_tr), "validation": slice(n_tr, len(Y))}
    out = {}
    for i, name in enumerate(OUTPUT_NAMES):
        entry = {"unit": OUTPUT_UNITS[i], "range_normaliser": float(y_range[i]), "std_normaliser": float(y_std[i])}
        for part, sl in parts.items():
            r = float(rmse(Y[sl, i], P[sl, i]))
            clean = ~flagged[sl]
            rc = float(rmse(Y[sl, i], P[sl, i], clean)) if clean.any() else float("nan")
            e = {"rmse": r, "nrmse_range_pct": 100 * r / y_range[i], "nrmse_std_pct": 100 * r / y_std[i],
                 "rmse_unflagged": rc, "paper_rmse": PAPER_TABLE1[name][part][0],
                 "paper_nrmse_pct": PAPER_TABLE1[name][part][1]}
            if floor is not None:
                f = floor[part][name]["floor_rmse"]
                e["noise_floor_rmse"] = f
                e["rmse_over_floor"] = r / f
                fc = floor.get(part + "_clean", {}).get(name, {}).get("floor_rmse")
                if fc is not None:
                    e["noise_floor_rmse_unflagged"] = fc
            entry[part] = e
        out[name] = entry
    return out


def print_table1(t):
    print("\nTable 1, one step ahead (teacher forced, state carried over the whole record)")
    print(f"{'output':<6} {'unit':<9} {'part':<10} {'RMSE':>8} {'%range':>7} {'%std':>7} {'floor':>8}   "
          f"{'paper RMSE':>10} {'paper %':>7}")
    for name, e in t.items():
        for part in ("training", "validation"):
            p = e[part]
            fl = f"{p['noise_floor_rmse']:8.3g}" if "noise_floor_rmse" in p else f"{'-':>8}"
            print(f"{name:<6} {e['unit']:<9} {part:<10} {p['rmse']:8.4g} {p['nrmse_range_pct']:7.2f} "
                  f"{p['nrmse_std_pct']:7.1f} {fl}   {p['paper_rmse']:10.3g} {p['paper_nrmse_pct']:7.1f}")
    print("%range: RMSE / (max - min) of the whole record; %std: RMSE / std of the training part; "
          "floor: noise floor estimate (noise_floor.cpp), if given")


def fmt_time(s):
    s = int(round(s))
    return f"{s // 60:d}:{s % 60:02d}"


# ---------------------------------------------------------------- training

def train(model, Vn_tr, Yn_tr, Vn_val_warm, Yn_val, warm, a, w_tr=None, log=print):
    """Stateful truncated BPTT over `streams` parallel, contiguous pieces of the training sequence.

    Each epoch cuts the training rows into `streams` consecutive pieces (a random phase shifts the
    cut points from epoch to epoch) and walks through them chunk by chunk; after every chunk the
    (h, c) of every piece is detached and carried into the next chunk of the same piece, so each
    piece sees its state continuously, as in MATLAB's SequenceLength training."""
    params = trainable_parameters(model)
    opt = torch.optim.Adam(params, lr=a.lr, weight_decay=a.l2)
    rng = np.random.default_rng(a.seed)
    n = len(Vn_tr)
    B, L = a.streams, a.chunk
    best = {"val": math.inf, "epoch": 0, "state": copy.deepcopy(model.state_dict())}
    history = []
    t0 = time.monotonic()
    limit = a.max_minutes * 60.0 if a.max_minutes > 0 else math.inf
    epochs, drop_every = a.epochs, a.lr_drop_every
    stopped_early = shortened = False
    epoch = 0
    while epoch < epochs:
        epoch += 1
        # piecewise-constant schedule (MATLAB's 'piecewise'): halve every drop_every epochs
        for g in opt.param_groups:
            g["lr"] = a.lr * 0.5 ** ((epoch - 1) // drop_every)
        offset = int(rng.integers(0, L))
        Ls = (n - offset) // B  # rows per piece; the last chunk of a piece may be shorter
        idx = offset + np.arange(B)[None, :] * Ls + np.arange(Ls)[:, None]  # Ls x B row indices
        V = Vn_tr[idx]  # Ls x B x 5
        Y = Yn_tr[idx]
        W = w_tr[idx] if w_tr is not None else None
        hc = None
        tot, cnt = 0.0, 0
        model.train()
        for s in range(0, Ls, L):
            out, hc = model(V[s:s + L], hc)
            hc = (hc[0].detach(), hc[1].detach())
            err = (out - Y[s:s + L]) ** 2
            if W is None:
                loss = err.mean()
            else:
                w = W[s:s + L].unsqueeze(-1)
                loss = (err * w).sum() / (4 * w.sum()).clamp_min(1.0)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            for p in params:  # MATLAB's GradientThreshold: l2 norm of each parameter tensor separately
                torch.nn.utils.clip_grad_norm_([p], a.clip)
            opt.step()
            tot += loss.item()
            cnt += 1
        train_loss = tot / cnt
        if epoch % a.val_every == 0 or epoch == epochs or epoch == 1:
            model.eval()
            with torch.no_grad():
                yv, _ = model(Vn_val_warm)
                val_loss = ((yv[warm:] - Yn_val) ** 2).mean().item()
            mark = ""
            if val_loss < best["val"]:
                best = {"val": val_loss, "epoch": epoch, "state": copy.deepcopy(model.state_dict())}
                mark = "*"
            el = time.monotonic() - t0
            left = min(el / epoch * (epochs - epoch), max(limit - el, 0.0))
            history.append({"epoch": epoch, "train_loss": train_loss, "val_loss": val_loss, "elapsed_s": el})
            log(f"epoch {epoch:5d}/{epochs}  train {train_loss:.5f}  val {val_loss:.5f}{mark:1s}  "
                f"lr {opt.param_groups[0]['lr']:.2e}  elapsed {fmt_time(el)}  left ~{fmt_time(left)}")
        el = time.monotonic() - t0
        if epoch == 10 and not shortened and el / epoch * epochs > 0.95 * limit:
            # A slow (e.g. shared) machine: rather than cutting the run off with the learning rate still
            # high, shrink the whole schedule once so it completes inside the budget. Such a run is not
            # bit-reproducible (it depends on the speed); the report records it.
            new_epochs = max(epoch + 1, int(0.9 * limit / (el / epoch)))
            log(f"at {el / epoch:.2f} s/epoch {epochs} epochs do not fit into --max-minutes {a.max_minutes:g}: "
                f"shortening the schedule to {new_epochs} epochs")
            drop_every = max(1, round(drop_every * new_epochs / epochs))
            epochs, shortened = new_epochs, True
        if epoch < epochs and el + el / epoch > limit:
            log(f"stopping after epoch {epoch}: the --max-minutes budget ({a.max_minutes:g} min) would be exceeded")
            stopped_early = True
            break
    model.load_state_dict(best["state"])
    return {"best_epoch": best["epoch"], "best_val_loss": best["val"], "epochs_run": epoch,
            "schedule_shortened_to_fit_time": shortened, "lr_drop_every_used": drop_every,
            "stopped_by_time_limit": stopped_early, "history": history,
            "train_seconds": time.monotonic() - t0}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", required=True, help="cycle-resolved CSV (see the docstring for columns)")
    ap.add_argument("--out", required=True, help="spec JSON to write")
    ap.add_argument("--report", help="write Table 1, hyperparameters and the loss history as JSON")
    ap.add_argument("--epochs", type=int, default=750)
    ap.add_argument("--seed", type=int, default=0, help="initial weights and chunk phases")
    ap.add_argument("--max-minutes", type=float, default=17.0,
                    help="wall-time budget of the training loop (0: none). If the first epochs show the "
                         "schedule cannot fit, it is shortened once; the loop also stops at the budget")
    ap.add_argument("--streams", type=int, default=16, help="parallel pieces of the training sequence (batch)")
    ap.add_argument("--chunk", type=int, default=32, help="truncated-BPTT length in cycles")
    ap.add_argument("--lr", type=float, default=2e-3, help="initial Adam learning rate")
    ap.add_argument("--lr-drop-every", type=int, default=0,
                    help="halve the learning rate every this many epochs (0: epochs/5)")
    ap.add_argument("--l2", type=float, default=1e-4, help="L2 regularisation (Adam weight_decay)")
    ap.add_argument("--clip", type=float, default=1.0, help="gradient threshold per parameter tensor")
    ap.add_argument("--val-every", type=int, default=5, help="validate (and maybe keep the model) every N epochs")
    ap.add_argument("--val-warmup", type=int, default=1000,
                    help="cycles before the validation part run to settle the state during training")
    ap.add_argument("--mask-flagged", action="store_true",
                    help="leave supervisor/misfire-flagged cycles out of the loss (default: train on all)")
    ap.add_argument("--test-steps", type=int, default=200, help="validation cycles embedded as test vector")
    ap.add_argument("--noise-floor", help="JSON from noise_floor.cpp to put beside the errors")
    ap.add_argument("--data-label", default="simulated HCCI plant data (examples/hcci/plant, hcci_collect_data)",
                    help="what the data is, for the spec's description")
    ap.add_argument("--nmpcgen", help="nmpcgen binary: run `nmpcgen check` on the written spec")
    ap.add_argument("--threads", type=int, default=2)
    a = ap.parse_args(argv)
    if a.lr_drop_every <= 0:
        a.lr_drop_every = max(1, a.epochs // 5)
    t_start = time.monotonic()

    torch.set_num_threads(a.threads)
    torch.use_deterministic_algorithms(True)
    torch.manual_seed(a.seed)

    cols = load_csv(a.data)
    with open(a.data, "rb") as f:
        data_sha = hashlib.sha256(f.read()).hexdigest()
    V, Y, flagged = build_dataset(cols)
    n_cycles = len(cols[OUTPUT_COLUMNS[0]])
    n_train_cycles = int(round(TRAIN_FRACTION * n_cycles))
    n_tr = n_train_cycles - 1  # rows of cycles 1 .. n_train_cycles-1
    if n_tr < 4 * a.streams or len(V) - n_tr < a.test_steps:
        raise SystemExit(f"{a.data}: {n_cycles} cycles is too short for {a.streams} streams and "
                         f"{a.test_steps} test steps")

    # z-score from the training part only: the validation part stays unseen
    v_mean, v_std = V[:n_tr].mean(0), V[:n_tr].std(0)
    y_mean, y_std = Y[:n_tr].mean(0), Y[:n_tr].std(0)
    if np.any(v_std <= 0) or np.any(y_std <= 0):
        raise SystemExit("a channel is constant over the training part; it cannot be z-scored")
    Vn, Yn = (V - v_mean) / v_std, (Y - y_mean) / y_std

    model = HcciNet(a.seed)
    n_params = sum(p.numel() for p in trainable_parameters(model))
    assert n_params == N_PARAMS, f"{n_params} trainable parameters, expected {N_PARAMS}"

    f32 = lambda x: torch.as_tensor(x, dtype=torch.float32)  # noqa: E731
    warm = min(a.val_warmup, n_tr)
    Vn_val_warm = f32(Vn[n_tr - warm:]).unsqueeze(1)
    Yn_val = f32(Yn[n_tr:]).unsqueeze(1)
    w_tr = f32(~flagged[:n_tr]) if a.mask_flagged else None
    print(f"data: {a.data}: {n_cycles} cycles, training rows {n_tr}, validation rows {len(V) - n_tr}, "
          f"flagged {100 * flagged.mean():.1f} % ({'masked from the loss' if a.mask_flagged else 'kept in the loss'})")
    print(f"model: {n_params} trainable parameters; {a.epochs} epochs of {a.streams} streams x {a.chunk}-cycle "
          f"chunks, Adam lr {a.lr:g} halved every {a.lr_drop_every} epochs, L2 {a.l2:g}, clip {a.clip:g}")
    res = train(model, f32(Vn[:n_tr]), f32(Yn[:n_tr]), Vn_val_warm, Yn_val, warm, a, w_tr)
    print(f"best validation loss {res['best_val_loss']:.5f} at epoch {res['best_epoch']} "
          f"({fmt_time(res['train_seconds'])} of training)")

    # Table 1 on the best model, in float64 as it is exported
    Pn = predict(model, Vn)
    P = y_mean + y_std * Pn
    all_y = np.stack([cols[c] for c in OUTPUT_COLUMNS], axis=1)
    y_range = all_y.max(0) - all_y.min(0)
    floor = None
    if a.noise_floor:
        with open(a.noise_floor) as f:
            floor = json.load(f)
    t1 = table1(Y, P, flagged, n_tr, y_range, y_std, floor)
    print_table1(t1)

    # export: the deterministic content only (no date, no timings)
    val_pct = ", ".join(f"{k} {v['validation']['nrmse_range_pct']:.2f} %" for k, v in t1.items())
    description = (
        f"HCCI engine, the paper's network (5-16-16-32-LSTM(4)-32-16-4, ReLU, {N_PARAMS} parameters) trained by "
        f"examples/hcci/training/train.py on {a.data_label}: {n_cycles} consecutive cycles (CSV sha256 "
        f"{data_sha[:16]}), chronological 85/15 split, z-score from the training part, training seed {a.seed}, "
        f"{res['epochs_run']} epochs, best validation at epoch {res['best_epoch']}. One-step validation RMSE "
        f"normalised by the data range: {val_pct}.")
    tv_rows = slice(n_tr, n_tr + a.test_steps)
    layers = copy.deepcopy(model).export_layers
    spec = export_spec(
        layers, name="hcci", description=description,
        inputs=HCCI_INPUTS, outputs=HCCI_OUTPUTS, network_inputs=HCCI_NETWORK_INPUTS,
        input_scaling={"offset": v_mean.tolist(), "scale": v_std.tolist()},
        output_scaling={"offset": y_mean.tolist(), "scale": y_std.tolist()},
        test_inputs=V[tv_rows], mpc=hcci_mpc_section(), tolerance=1e-9)
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    with open(a.out, "w") as f:
        json.dump(spec, f, indent=1)
        f.write("\n")
    print(f"wrote {a.out}")

    check = None
    if a.nmpcgen:
        r = subprocess.run([a.nmpcgen, "check", a.out], capture_output=True, text=True)
        check = (r.stdout + r.stderr).strip()
        print(check)
        if r.returncode != 0 or "OK" not in r.stdout:
            raise SystemExit("nmpcgen check failed")

    if a.report:
        report = {
            "data": {"file": os.path.basename(a.data), "sha256": data_sha, "cycles": n_cycles,
                     "training_rows": n_tr, "validation_rows": len(V) - n_tr,
                     "flagged_fraction": float(flagged.mean()),
                     "flagged_cycles": "masked from the loss" if a.mask_flagged else "kept in inputs and loss"},
            "model": {"trainable_parameters": n_params, "structure": "5-16-16-32-LSTM(4)-32-16-4 ReLU, one LSTM bias"},
            "hyperparameters": {k: getattr(a, k) for k in ("epochs", "seed", "streams", "chunk", "lr", "lr_drop_every",
                                                            "l2", "clip", "val_every", "val_warmup", "mask_flagged",
                                                            "max_minutes", "threads")},
            "training": {k: res[k] for k in ("best_epoch", "best_val_loss", "epochs_run", "lr_drop_every_used",
                                             "schedule_shortened_to_fit_time", "stopped_by_time_limit",
                                             "train_seconds")},
            "normalisation": {
                "nrmse_range_pct": "100 * RMSE / (max - min) of the measured output over the whole record "
                                   "(train + validation); the paper's percentages imply this normaliser",
                "nrmse_std_pct": "100 * RMSE / standard deviation of the output over the training part "
                                 "(the z-score scale; its square is the per-channel training loss)"},
            "evaluation": "one step ahead: measured imep/ca50 of the previous cycle fed back (teacher forcing), "
                          "LSTM state carried from zero over the whole record, float64",
            "table1": t1,
            "noise_floor": floor,
            "nmpcgen_check": check,
            # the network part of the spec (network_hash.py): still this report's network after the
            # spec's mpc section changed
            "network_hash": network_hash(spec),
            "total_seconds": time.monotonic() - t_start,
            "history": res["history"],
        }
        with open(a.report, "w") as f:
            json.dump(report, f, indent=1)
            f.write("\n")
        print(f"wrote {a.report}")
    print(f"total wall time {fmt_time(time.monotonic() - t_start)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
