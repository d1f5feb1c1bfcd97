"""The "mpc" section written into the trained HCCI spec.

Kept apart from train.py so the solver engineer can tune weights without touching the training
code. Physical units throughout (bar, CAD aTDC, ppm, bar/CAD, ms, CAD); bounds follow the paper's
constraint table, with the experiment's NOx limit of 300 ppm.
"""


def hcci_mpc_section():
    soft = {"soft": True, "zl": 10.0, "zu": 10.0, "Zl": 100.0, "Zu": 100.0}
    return {
        "horizon": 3,
        "terminal_weight": 0.0,
        "outputs": [
            {"signal": "imep", "weight": 3.0, "reference": 3.0, "lower": 1.0, "upper": 6.0, **soft},
            {"signal": "ca50", "weight": 1.0, "reference": 6.0, "lower": 0.0, "upper": 17.0, **soft},
            # no lower bound (a NOx >= 0 bound only penalises negative predictions at low load); the
            # upper bound is a 50 ppm back-off below the experiment's 300 ppm (docs/hcci.md, section 4)
            {"signal": "nox", "weight": 1.0, "reference": 0.0, "upper": 250.0,
             "soft": True, "zu": 10.0, "Zu": 100.0},
            # MPRR is only a constraint (not in the paper's cost)
            {"signal": "mprr", "upper": 15.0, "lower": 0.0, **soft},
        ],
        "inputs": [
            {"signal": "doi_fuel", "weight": 0.001, "lower": 0.0, "upper": 1.5, "rate_weight": 0.1},
            {"signal": "doi_water", "weight": 0.001, "lower": 0.0, "upper": 1.0, "rate_weight": 0.1},
            {"signal": "nvo", "weight": 0.0, "lower": 150.0, "upper": 360.0, "rate_weight": 0.1},
        ],
        # offset-free tracking: output-disturbance estimate, gain 0.2 (about five cycles of averaging)
        "disturbance": {"outputs": [{"signal": o, "gain": 0.2} for o in ("imep", "ca50", "nox", "mprr")]},
        "solver": {"mode": "sqp", "max_iterations": 3, "globalization": "merit_backtracking",
                   "max_line_search_steps": 4,
                   # (qp.max_iterations: the method's default, 30 interior-point iterations or, for
                   # the active set that auto picks here, 2 x (sides + soft sides) active-set changes)
                   "qp": {"method": "auto", "tolerance": 1e-8}},
    }
