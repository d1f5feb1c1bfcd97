#!/usr/bin/python3
"""End-to-end smoke test of the HCCI training pipeline (well under a minute on two cores).

    /usr/bin/python3 test_training_smoke.py PATH/TO/hcci_collect_data PATH/TO/nmpcgen

1. collects 3000 cycles with the plant simulator;
2. trains a few epochs with train.py and checks: 2260 trainable parameters, the validation loss fell
   below its first-epoch value, the spec passes `nmpcgen check` (which re-computes the embedded test
   vectors with the C++ reference model), the report has Table 1 with finite values, the spec carries
   the mpc section of mpc_section.py;
3. trains twice more with the same seed (tiny run) and checks the exported weights are identical.
Prints PASS or FAIL and exits 0 or 1.
"""
import json
import math
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
TRAIN = HERE / "train.py"
PY = "/usr/bin/python3"  # the interpreter with torch; the python3 first on PATH may not have it

failures = []


def check(cond, what):
    print(("  ok    " if cond else "  FAIL  ") + what)
    if not cond:
        failures.append(what)
    return cond


def run(cmd, **kw):
    r = subprocess.run([str(c) for c in cmd], capture_output=True, text=True, **kw)
    if r.returncode != 0:
        print(f"command failed ({r.returncode}): {' '.join(map(str, cmd))}\n{r.stdout}\n{r.stderr}")
    return r


def train(data, out, report, *extra):
    return run([PY, TRAIN, "--data", data, "--out", out, "--report", report, "--streams", "8",
                "--threads", "2", *extra])


def main():
    if len(sys.argv) != 3:
        print(__doc__)
        return 2
    collector, nmpcgen = sys.argv[1], sys.argv[2]
    t0 = time.monotonic()
    sys.path.insert(0, str(HERE))
    import train as train_mod  # noqa: E402  (count the parameters of the very class train.py uses)
    from mpc_section import hcci_mpc_section  # noqa: E402

    n = sum(p.numel() for p in train_mod.HcciNet(0).parameters() if p.requires_grad)
    check(n == 2260, f"HcciNet has 2260 trainable parameters (got {n})")

    with tempfile.TemporaryDirectory(prefix="hcci_train_smoke_") as tmp:
        tmp = Path(tmp)
        data = tmp / "data.csv"
        r = run([collector, "--cycles", "3000", "--seed", "1", "--out", data])
        if not check(r.returncode == 0 and data.exists(), "collector wrote 3000 cycles"):
            return finish(t0)

        spec_path, report_path = tmp / "spec.json", tmp / "report.json"
        r = train(data, spec_path, report_path, "--epochs", "25", "--val-every", "1", "--seed", "0")
        if not check(r.returncode == 0, "train.py ran (25 epochs)"):
            return finish(t0)
        rep = json.loads(report_path.read_text())
        spec = json.loads(spec_path.read_text())
        check(rep["model"]["trainable_parameters"] == 2260, "report: 2260 trainable parameters")
        hist = rep["history"]
        first, best = hist[0]["val_loss"], rep["training"]["best_val_loss"]
        check(hist[0]["epoch"] == 1 and best < first,
              f"validation loss decreased from the first epoch ({first:.4f} -> best {best:.4f})")

        r = run([nmpcgen, "check", spec_path])
        check(r.returncode == 0 and "OK" in r.stdout, f"nmpcgen check: {r.stdout.strip() or r.stderr.strip()}")

        t1 = rep.get("table1", {})
        keys_ok = all(
            all(math.isfinite(t1[o][part][k]) for part in ("training", "validation")
                for k in ("rmse", "nrmse_range_pct", "nrmse_std_pct"))
            and math.isfinite(t1[o]["range_normaliser"]) and math.isfinite(t1[o]["std_normaliser"])
            for o in ("imep", "ca50", "nox", "mprr")) if set(t1) == {"imep", "ca50", "nox", "mprr"} else False
        check(keys_ok, "report: Table 1 has rmse/nrmse_range_pct/nrmse_std_pct, finite, for all outputs")
        check(all(k in rep for k in ("data", "hyperparameters", "training", "normalisation", "history")),
              "report: data, hyperparameters, training, normalisation, history present")
        check(spec.get("name") == "hcci" and spec.get("mpc") == hcci_mpc_section(),
              "spec: name hcci, mpc section from mpc_section.py")
        tv = spec.get("test_vectors", [])
        check(len(tv) == 1 and len(tv[0]["inputs"]) >= 100 and tv[0]["tolerance"] == 1e-9,
              "spec: >= 100 embedded test-vector steps at tolerance 1e-9")
        check("seed 0" in spec.get("description", "") and "3000" in spec.get("description", ""),
              "spec: description names the seed and the cycle count")

        # reproducibility: same seed twice -> identical weights and scaling (tiny run)
        nets = []
        for i in range(2):
            s, rp = tmp / f"rep{i}.json", tmp / f"rep{i}.report.json"
            r = train(data, s, rp, "--epochs", "3", "--seed", "7", "--test-steps", "100")
            if r.returncode == 0:
                nets.append(json.loads(s.read_text())["network"])
        check(len(nets) == 2 and nets[0] == nets[1], "same seed twice gives identical exported weights")
    return finish(t0)


def finish(t0):
    dt = time.monotonic() - t0
    if failures:
        print(f"FAIL: {len(failures)} check(s) failed ({dt:.1f} s)")
        return 1
    print(f"PASS ({dt:.1f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
