#!/usr/bin/python3
"""Derives the polynomial of the float build's tanh (templates/model.c.mustache, is_float).

Below |s| < 0.55 the float tanh is the odd polynomial s + s u P(u), u = s^2, with P of degree 4; above,
(1 - e) / (1 + e) with e = expf(-2 |s|). This script finds P's coefficients as the minimax fit of the
relative error of the result on [0, 0.55] (a linear program on 2001 points, tanh in 40 digits) and prints
them rounded to float. The fit's own error is 0.0175 ulp of float; the rounding of the Horner chain adds
the rest: activation_accuracy_rqf3 measures 1.3 ulp at worst over both branches (bound: 2 ulp).

Run: /usr/bin/python3 templates/float_tanh_fit.py
"""
import mpmath as mp
import numpy as np
from scipy.optimize import linprog

mp.mp.dps = 40
LIMIT = 0.55   # below it the polynomial; above, e = exp(-2|s|) <= 0.333 keeps (1 - e)/(1 + e) at <= 2 ulp
DEGREE = 4     # of P in u: 5 coefficients
POINTS = 2000


def tail(u):
    """(tanh(x) - x) / x^3 at u = x^2: the part of tanh that P approximates."""
    if u == 0:
        return mp.mpf(-1) / 3
    x = mp.sqrt(u)
    return (mp.tanh(x) - x) / x**3


def main():
    us = [mp.mpf(LIMIT) ** 2 * i / POINTS for i in range(POINTS + 1)]
    target = np.array([float(tail(u)) for u in us])
    u = np.array([float(v) for v in us])
    # the error of tanh relative to its value, in ulp of float: u (P - tail) / (tanh(x) / x) * 2^24
    weight = np.array([float(v * mp.sqrt(v) / mp.tanh(mp.sqrt(v))) if v > 0 else 0.0 for v in us]) * 2.0**24
    powers = np.vander(u, DEGREE + 1, increasing=True)
    # variables: the coefficients and the bound t; minimise t subject to |weight (P(u) - tail)| <= t
    ones = np.ones((len(u), 1))
    a_ub = np.vstack([np.hstack([weight[:, None] * powers, -ones]), np.hstack([-weight[:, None] * powers, -ones])])
    b_ub = np.concatenate([weight * target, -weight * target])
    cost = np.zeros(DEGREE + 2)
    cost[-1] = 1
    fit = linprog(cost, A_ub=a_ub, b_ub=b_ub, bounds=[(None, None)] * (DEGREE + 2), method="highs")
    if not fit.success:
        raise SystemExit("float_tanh_fit: the linear program failed: " + fit.message)
    print("minimax error of the fit: %.3g ulp of float" % fit.x[-1])
    print("coefficients of P, u^0 first:", ", ".join("%.9gf" % np.float32(c) for c in fit.x[:-1]))


if __name__ == "__main__":
    main()
