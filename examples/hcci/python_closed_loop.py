"""The HCCI controller from Python, start to finish: load the spec, generate the solver with its Python
module (nmpcgen generate --python), build it, run 200 cycles on the plant simulator and plot them.

    /usr/bin/python3 examples/hcci/python_closed_loop.py [--build build] [--spec specs/hcci.json]
                                                         [--out out/python] [--cycles 200] [--module-dir DIR]

--build is the nmpcgen build folder: its generator/nmpcgen and the plant's module hcci_plant
(examples/hcci/plant/python_plant.cpp, built when pybind11 is installed). --module-dir uses a module built
before instead of generating and building one. Writes OUT/python_closed_loop.png (no display needed) and
prints the IMEP and CA50 tracking over the settled cycles (10 to 49 after each reference step).
"""
import argparse
import json
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]


def generate_and_build(nmpcgen, spec, out):
    """nmpcgen generate --python, then the generated CMakeLists.txt builds the module for this Python."""
    gen, build = out / "gen", out / "gen-build"
    subprocess.run([str(nmpcgen), "generate", str(spec), "-o", str(gen), "--python", "-q"], check=True)
    subprocess.run(["cmake", "-S", str(gen), "-B", str(build), "-DCMAKE_BUILD_TYPE=Release",
                    f"-DPython3_EXECUTABLE={sys.executable}"], check=True, stdout=subprocess.DEVNULL)
    subprocess.run(["cmake", "--build", str(build), "-j2"], check=True, stdout=subprocess.DEVNULL)
    return build


def run(nmpc, plant_module, cycles):
    """The loop of examples/hcci/closed_loop_core.cpp (SQP, IMEP steps, CA50 at 6 CAD aTDC)."""
    levels = [2.0, 3.5, 2.5, 4.5, 3.0, 5.0]
    imep, ca50 = nmpc.output_names.index("imep"), nmpc.output_names.index("ca50")
    u_warm = np.array([0.6, 0.5, 226.0])  # low load, CA50 ~ 6 CAD (the C loop's warm-up point)
    plant = plant_module.Plant(seed=1, noise=True)
    plant.set_steady_state(u_warm)
    model, solver = nmpc.Model(), nmpc.Solver()
    for w in range(100):  # the observer forgets its arbitrary start
        y = plant.step(u_warm).y
        if w == 0:
            model.y_prev[:] = y
        model.observe(u_warm, y)
    ref = solver.y_ref[0].copy()
    u_prev = u_warm
    log = {"ref": [], "y": [], "y_pred": [], "u": [], "status": []}
    for k in range(cycles):
        ref[imep], ref[ca50] = levels[(k // 50) % len(levels)], 6.0
        solver.set_initial_state(model.x, model.y_prev, u_prev)
        solver.set_reference(ref)
        status = solver.solve()
        u = solver.control
        y = plant.step(u).y
        log["y_pred"].append(model.observe(u, y))
        log["ref"].append(ref.copy())
        log["y"].append(y)
        log["u"].append(u)
        log["status"].append(status.name)
        u_prev = u
    return {key: np.array(v) if key != "status" else v for key, v in log.items()}


def plot(nmpc, log, path):
    import matplotlib
    matplotlib.use("Agg")  # files only, no display
    import matplotlib.pyplot as plt

    k = np.arange(len(log["y"]))
    fig, ax = plt.subplots(5, 1, figsize=(9, 11), sharex=True)
    for row, (name, unit) in enumerate([("imep", "bar"), ("ca50", "CAD aTDC"), ("nox", "ppm"), ("mprr", "bar/CAD")]):
        i = nmpc.output_names.index(name)
        ax[row].plot(k, log["y"][:, i], "b", lw=1, label="measured")
        ax[row].plot(k, log["y_pred"][:, i], "k", lw=0.8, label="model, one step")
        if name in ("imep", "ca50"):
            ax[row].plot(k, log["ref"][:, i], "r--", lw=1, label="reference")
        ax[row].set_ylabel(f"{name} [{unit}]")
    ax[2].axhline(300, color="r", ls=":", lw=1)
    ax[3].axhline(15, color="r", ls=":", lw=1)
    ax[0].legend(loc="upper right", fontsize=8)
    scale = {"doi_fuel": 1.0, "doi_water": 1.0, "nvo": 0.01}
    for j, name in enumerate(nmpc.input_names):
        ax[4].step(k, log["u"][:, j] * scale[name], where="post", lw=1,
                   label=name + (" / 100" if scale[name] != 1 else ""))
    ax[4].set_ylabel("inputs [ms, CAD]")
    ax[4].set_xlabel("cycle")
    ax[4].legend(loc="upper right", fontsize=8)
    fig.suptitle("HCCI NMPC from Python (nmpcgen generate --python) on the plant simulator")
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--build", type=Path, default=ROOT / "build")
    ap.add_argument("--spec", type=Path, default=ROOT / "specs" / "hcci.json")
    ap.add_argument("--out", type=Path, default=ROOT / "out" / "python")
    ap.add_argument("--cycles", type=int, default=200)
    ap.add_argument("--module-dir", type=Path)
    a = ap.parse_args()
    if a.cycles < 1:
        ap.error("--cycles must be at least 1")
    plant_dir = a.build / "examples" / "hcci" / "plant"
    if not list(plant_dir.glob("hcci_plant*.so")):
        sys.exit(f"python_closed_loop: no plant module in {plant_dir}: build the project with pybind11 installed "
                 "(cmake --build BUILD --target hcci_plant_python)")
    spec = json.loads(a.spec.read_text())  # "load the spec": its name is the module's
    a.out.mkdir(parents=True, exist_ok=True)
    module_dir = a.module_dir or generate_and_build(a.build / "generator" / "nmpcgen", a.spec, a.out)
    sys.path[:0] = [str(module_dir), str(plant_dir)]
    nmpc = __import__(spec["name"] + "_nmpc")
    import hcci_plant

    log = run(nmpc, hcci_plant, a.cycles)
    settled = np.array([k % 50 >= 10 for k in range(a.cycles)])
    err = log["y"] - log["ref"]
    rmse = {n: float(np.sqrt(np.mean(err[settled, nmpc.output_names.index(n)] ** 2))) if settled.any() else 0.0
            for n in ("imep", "ca50")}
    png = a.out / "python_closed_loop.png"
    plot(nmpc, log, png)
    counts = {s: log["status"].count(s) for s in sorted(set(log["status"]))}
    print(f"{a.cycles} cycles: settled IMEP RMSE {rmse['imep']:.3f} bar, CA50 RMSE {rmse['ca50']:.3f} CAD, "
          f"statuses {counts}")
    print(f"wrote {png}")


if __name__ == "__main__":
    main()
