"""The Python binding of the generated HCCI solver (nmpcgen generate --python).

1. A closed loop in Python, the solver's module against the plant's (examples/hcci/plant/python_plant.cpp),
   done the way examples/hcci/closed_loop_core.cpp does it, SQP and RTI: every control and every status
   must equal those of the C closed loop (hcci_closed_loop, its cycles.csv with 17 significant digits)
   bit for bit; both solvers are built with CMAKE_BUILD_TYPE=Release.
2. The API: shapes checked with ValueError naming the argument, the Status enum, views of the solver's
   memory, step / step_jac / observe against each other.

usage: test_python_binding.py SOLVER_MODULE_DIR PLANT_MODULE_DIR HCCI_CLOSED_LOOP WORK_DIR
"""
import csv
import json
import subprocess
import sys
from pathlib import Path

import numpy as np

CYCLES = 150  # three reference segments (two steps), plenty of active NOx/bound rows on the way
SEED = 3


def c_closed_loop(exe, work, mode):
    out = work / f"c_{mode}"
    subprocess.run([exe, "--cycles", str(CYCLES), "--seed", str(SEED), "--mode", mode, "--out", str(out)],
                   check=True, stdout=subprocess.DEVNULL)
    with open(out / "cycles.csv") as f:
        rows = list(csv.DictReader(f))
    return rows, json.loads((out / "summary.json").read_text())["config"]


def python_closed_loop(h, hp, config, mode):
    """examples/hcci/closed_loop_core.cpp, run_closed_loop(), without bias correction or preview."""
    ref_cfg = config["reference"]
    levels, seg, ca50_ref = ref_cfg["imep_levels_bar"], ref_cfg["segment_cycles"], ref_cfg["ca50_cad"]
    wi = config["warmup_inputs"]
    u_warm = np.array([wi["doi_fuel_ms"], wi["doi_water_ms"], wi["nvo_cad"]])
    imep = h.output_names.index("imep")
    ca50 = h.output_names.index("ca50")

    plant = hp.Plant(seed=config["seed"], noise=config["noise"], mismatch=config["mismatch"])
    plant.set_steady_state(u_warm)
    obs = h.Model()
    for w in range(config["warmup_cycles"]):
        y = plant.step(u_warm).y
        if w == 0:
            obs.y_prev[:] = y
        obs.observe(u_warm, y)

    s = h.Solver()
    s.options.rti = mode == "rti"
    spec_ref = s.y_ref[0].copy()

    def set_references(k):
        for i in range(h.N + 1):
            ref = spec_ref.copy()
            ref[imep] = levels[(k // seg) % len(levels)]
            ref[ca50] = ca50_ref
            s.set_reference(ref, stage=i)

    u_prev = u_warm.copy()
    controls, statuses, measured = [], [], []
    for k in range(CYCLES):
        s.set_initial_state(obs.x, obs.y_prev, u_prev)
        if mode == "sqp":
            set_references(k)
            status = s.solve()
        else:
            if k == 0:
                set_references(k)
                s.prepare()
            status = s.feedback()
        u = s.control
        y = plant.step(u).y
        if mode == "rti" and k + 1 < CYCLES:
            set_references(k + 1)
            s.prepare()
        obs.observe(u, y)
        u_prev = u
        controls.append(u)
        statuses.append(status)
        measured.append(y)
    return controls, statuses, measured


def compare_loop(h, hp, exe, work, mode):
    rows, config = c_closed_loop(exe, work, mode)
    controls, statuses, measured = python_closed_loop(h, hp, config, mode)
    names = ["doi_fuel_ms", "doi_water_ms", "nvo_cad"]
    ynames = ["imep_bar", "ca50_cad", "nox_ppm", "mprr_bar_per_cad"]
    assert len(rows) == CYCLES, f"{mode}: the C loop wrote {len(rows)} rows, expected {CYCLES}"
    mismatches = []
    for k, (row, u, st, y) in enumerate(zip(rows, controls, statuses, measured)):
        c_u = [float(row[n]) for n in names]
        c_y = [float(row[n]) for n in ynames]
        if list(u) != c_u or int(row["status"]) != int(st) or list(y) != c_y:
            mismatches.append(f"cycle {k}: Python u {list(u)} status {st.name} y {list(y)}; "
                              f"C u {c_u} status {row['status']} y {c_y}")
    assert not mismatches, f"{mode}: {len(mismatches)} of {CYCLES} cycles differ; first: {mismatches[0]}"
    counts = {}
    for st in statuses:
        counts[st.name] = counts.get(st.name, 0) + 1
    spread = np.ptp(np.array(controls), axis=0)
    # a loop that never moved its inputs would compare equal too easily
    assert spread[0] > 0.1 and spread[2] > 5, f"{mode}: the controls hardly moved: range {spread}"
    print(f"{mode}: {CYCLES} cycles, every control and status equal to the C closed loop's bit for bit; "
          f"statuses {counts}; input ranges {np.round(spread, 3).tolist()}")


def expect_value_error(fn, message):
    try:
        fn()
    except ValueError as e:
        assert str(e) == message, f"ValueError {str(e)!r}, expected {message!r}"
        return
    raise AssertionError(f"no ValueError, expected {message!r}")


def check_api(h):
    s, m = h.Solver(), h.Model()
    assert (h.N, h.NX, h.NU, h.NY, h.NV, h.NG) == (3, 8, 3, 4, 5, 7), (h.N, h.NX, h.NU, h.NY, h.NV, h.NG)
    assert h.input_names == ("doi_fuel", "doi_water", "nvo") and h.output_names == ("imep", "ca50", "nox", "mprr")
    assert h.row_names[3] == "y_imep" and len(h.row_names) == h.NG
    x, y, u = np.zeros(8), s.y_ref[0].copy(), s.u_ref.copy()

    expect_value_error(lambda: s.set_initial_state(np.zeros(3), y, u), "x: expected shape (8,), got (3,)")
    expect_value_error(lambda: s.set_initial_state(x, y, np.zeros((3, 1))), "u_prev: expected shape (3,), got (3, 1)")
    expect_value_error(lambda: s.set_reference(np.zeros((3, 4))), "y_ref: expected shape (4, 4), got (3, 4)")
    expect_value_error(lambda: s.set_reference(y, stage=4), "stage: 4 outside 0..3")
    expect_value_error(lambda: s.set_output_weight("lambda", 1.0), "output: unknown name 'lambda'; valid: imep, ca50, nox, mprr")
    expect_value_error(lambda: s.set_input_weight(3, 1.0, 1.0), "input: index 3 outside 0..2")
    expect_value_error(lambda: s.set_row_bounds("y_nox", 5.0, 1.0), "lower, upper: lower 5.000000 > upper 1.000000")
    expect_value_error(lambda: m.observe(u, np.zeros(5)), "y_measured: expected shape (4,), got (5,)")
    expect_value_error(lambda: h.Model.step(x, np.zeros(4)), "v: expected shape (5,), got (4,)")
    expect_value_error(lambda: m.warmup(np.zeros(3), np.zeros((1, 4))), "u: expected shape (n, 3), got (3,)")
    expect_value_error(lambda: m.warmup(np.zeros((2, 3)), np.zeros((1, 4))), "y: expected shape (2, 4), got (1, 4)")

    try:
        s.set_output_weight(1.5, 1.0)
        raise AssertionError("no TypeError for a float index")
    except TypeError as e:
        assert str(e) == "output: expected an index (int) or a name (str), got float", str(e)

    # views: writes go into the solver, setters show in the views
    s.set_output_weight("ca50", 0.25)
    assert s.w_y[1] == 0.25
    s.set_row_bounds("y_nox", 0.0, 250.0)
    assert s.g_upper[h.row_names.index("y_nox")] == 250.0
    wy = s.w_y
    wy[0] = 7.0
    assert s.w_y[0] == 7.0, "w_y is not a view of the solver's memory"
    s.options.max_sqp_iterations = 5
    assert s.options.max_sqp_iterations == 5
    s.reset()
    assert s.w_y[0] != 7.0 and s.options.max_sqp_iterations == 3
    assert s.options.rti_preparation_iterations == 2  # specs/hcci.json

    # a solve, its status as an enum with the C name, and the plan's shapes
    yp = m.observe(u, y)
    s.set_initial_state(m.x, y, u)
    s.set_reference(y)
    st = s.solve()
    assert isinstance(st, h.Status) and st == s.stats.status, (st, s.stats.status)
    assert st.name == s.stats.status_string == h.status_string(int(st)), (st.name, s.stats.status_string)
    assert h.status_string(6) == "UNKNOWN" and h.Status.READY.name == "READY" and int(h.Status.INFEASIBLE) == 7
    assert s.stats.sqp_iterations >= 1 and s.stats.qp_iterations >= 1
    p = s.plan
    assert p.u.shape == (3, 3) and p.y.shape == (3, 4) and p.x.shape == (4, 8)
    assert np.array_equal(p.u[0], s.control)
    # stats is a view: the next solve updates the object already held
    stats = s.stats
    assert stats.sqp_iterations > 1, stats.sqp_iterations  # so that the next assertion can fail
    s.options.max_sqp_iterations = 1
    s.solve()
    assert stats.sqp_iterations == 1

    # Model: step and step_jac agree, observe advances x by step; the Jacobian against differences
    v = h.Model.network_input(u, m.y_prev)
    xn, yy = h.Model.step(m.x, v)
    xn2, yy2, A, B, C, D = h.Model.step_jac(m.x, v)
    assert np.array_equal(xn, xn2) and np.array_equal(yy, yy2)
    assert A.shape == (8, 8) and B.shape == (8, 5) and C.shape == (4, 8) and D.shape == (4, 5)
    e = 1e-6
    fd = (h.Model.step(m.x, v + e * np.eye(5)[2])[1] - h.Model.step(m.x, v - e * np.eye(5)[2])[1]) / (2 * e)
    assert np.allclose(fd, D[:, 2], rtol=1e-5, atol=1e-6), (fd, D[:, 2])
    x_before = m.x.copy()
    pred = m.observe(u, y)
    xs, ys = h.Model.step(x_before, h.Model.network_input(u, y))
    assert np.array_equal(m.x, xs) and np.array_equal(pred, ys)
    # lists convert like arrays
    assert np.array_equal(h.Model.network_input(list(u), list(y)), h.Model.network_input(u, y))
    print("API: 11 shape/value errors with their messages, views, Status, plan, Model step/step_jac/observe: OK")


def main():
    if len(sys.argv) != 5:
        sys.exit(__doc__)
    solver_dir, plant_dir, exe, work = sys.argv[1], sys.argv[2], sys.argv[3], Path(sys.argv[4])
    work.mkdir(parents=True, exist_ok=True)
    sys.path[:0] = [solver_dir, plant_dir]
    import hcci_nmpc as h
    import hcci_plant as hp
    check_api(h)
    for mode in ("sqp", "rti"):
        compare_loop(h, hp, exe, work, mode)
    print("PASS")


if __name__ == "__main__":
    main()
