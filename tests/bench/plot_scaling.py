#!/usr/bin/env python3
"""Plot of docs/performance.md: time against the horizon N from `nmpc_bench --scaling M --csv FILE`.

    /usr/bin/python3 tests/bench/plot_scaling.py FILE docs/performance_scaling.png
"""
import csv
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def main(src, dst):
    rows = [r for r in csv.DictReader(open(src)) if r["precision"] == "double"]
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4.2))
    for method, marker in (("riccati", "o"), ("condensed", "s"), ("active_set", "D")):
        pts = sorted({int(r["N"]): r for r in rows if r["qp_method"] == method}.items())
        if not pts:
            continue
        n = [p[0] for p in pts]
        ax1.plot(n, [float(p[1]["qp_median_us"]) for p in pts], marker=marker, label=f"one QP, {method}")
        ax1.plot(n, [float(p[1]["solve_median_us"]) for p in pts], marker=marker, linestyle="--",
                 label=f"full NMPC cycle (3 SQP it.), {method}")
        if method != "active_set":  # (its iterations are active-set changes, not comparable)
            ax2.plot(n, [float(p[1]["qp_us_per_iteration_per_stage"]) for p in pts], marker=marker,
                     label=f"{method}")
    # the HPIPM figures on this machine class (one QP of the same structure)
    hp_n = [3, 10, 20]
    ax1.plot(hp_n, [72, 266, 484], "k^:", label="HPIPM, partial condensing (issue)")
    ax1.plot(hp_n, [26, 98, 357], "kv:", label="HPIPM, full condensing (issue)")
    ax1.set_xscale("log")
    ax1.set_yscale("log")
    ax1.set_xlabel("horizon N")
    ax1.set_ylabel("median time [us]")
    ax1.set_title("HCCI structure (NZ = 13, NU = 3, NG = 7)")
    ax1.grid(True, which="both", alpha=0.3)
    ax1.legend(fontsize=7)
    ax2.set_xscale("log")
    ax2.set_xlabel("horizon N")
    ax2.set_ylabel("QP time per IPM iteration and stage [us]")
    ax2.set_title("linear in N: constant per stage (Riccati)")
    ax2.set_ylim(bottom=0)
    ax2.grid(True, which="both", alpha=0.3)
    ax2.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(dst, dpi=110)


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
