#!/usr/bin/python3
"""Figures of an HCCI closed-loop run (hcci_closed_loop), after the paper's Fig. 3 and Fig. 4.

    /usr/bin/python3 plot_closed_loop.py [DIR]        (DIR: the run's --out folder, default out/hcci)

Reads DIR/cycles.csv and DIR/summary.json, writes
  DIR/fig3_tracking.png     IMEP (reference dashed red, measured blue, model prediction black), CA50 with
                            its reference, NOx and MPRR with their limits, the three actuators;
  DIR/fig4_lstm_states.png  the observer's LSTM states: cell states black, hidden states blue.
Colours follow the paper: "experimental data shown in blue, DNN model data in black and reference shown in
dashed red".
"""
import csv
import json
import math
import re
import sys
from pathlib import Path


def load_columns(path):
    """cycles.csv as {column: [float]}."""
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    if len(rows) < 2:
        raise ValueError(f"{path}: no data rows")
    header, data = rows[0], rows[1:]
    cols = {h: [] for h in header}
    for r in data:
        if len(r) != len(header):
            raise ValueError(f"{path}: a row has {len(r)} fields, the header {len(header)}")
        for h, v in zip(header, r):
            cols[h].append(float(v))
    return cols


def main(argv):
    if len(argv) > 2 or (len(argv) == 2 and argv[1] in ("-h", "--help")):
        print(__doc__.strip())
        return 0 if len(argv) == 2 else 2
    out = Path(argv[1] if len(argv) == 2 else "out/hcci")
    csv_path, summary_path = out / "cycles.csv", out / "summary.json"
    for p in (csv_path, summary_path):
        if not p.is_file():
            print(f"plot_closed_loop: {p} does not exist (run hcci_closed_loop --out {out} first)", file=sys.stderr)
            return 1
    try:
        c = load_columns(csv_path)
        with open(summary_path) as f:
            s = json.load(f)
    except (ValueError, json.JSONDecodeError) as e:
        print(f"plot_closed_loop: {e}", file=sys.stderr)
        return 1

    try:
        import matplotlib
    except ImportError:
        print("plot_closed_loop: matplotlib is not installed (apt-get install python3-matplotlib)", file=sys.stderr)
        return 3
    matplotlib.use("Agg")  # files only, no display
    import matplotlib.pyplot as plt

    k = c["cycle"]
    cfg = s.get("config", {})
    v = s.get("violations", {})
    trained = s.get("spec", {}).get("trained", True)
    title = (f"HCCI NMPC on the plant simulator: {int(s.get('cycles', len(k)))} cycles, plant "
             f"{cfg.get('mismatch', '?')}, noise {'on' if cfg.get('noise', True) else 'off'}, {cfg.get('mode', '?')}"
             f" - IMEP RMSE {s['imep_rmse_bar']:.3f} bar, CA50 RMSE {s['ca50_rmse_cad']:.2f} CAD")
    if not trained:
        title += "\n(spec UNTRAINED: placeholder weights, figures not meaningful)"

    # ---- Fig. 3: tracking, constraints, actuators
    panels = [
        ("IMEP [bar]", "imep_bar", "imep_pred_bar", "imep_ref_bar", None),
        ("CA50 [CAD aTDC]", "ca50_cad", "ca50_pred_cad", "ca50_ref_cad", None),
        ("NOx [ppm]", "nox_ppm", "nox_pred_ppm", None, v.get("nox", {}).get("upper", 300.0)),
        ("MPRR [bar/CAD]", "mprr_bar_per_cad", "mprr_pred_bar_per_cad", None, v.get("mprr", {}).get("upper", 15.0)),
        ("DOI fuel [ms]", "doi_fuel_ms", None, None, None),
        ("DOI water [ms]", "doi_water_ms", None, None, None),
        ("NVO [CAD]", "nvo_cad", None, None, None),
    ]
    fig, axes = plt.subplots(len(panels), 1, sharex=True, figsize=(11, 13))
    for i, (ax, (label, meas, pred, ref, limit)) in enumerate(zip(axes, panels)):
        is_input = pred is None and ref is None and limit is None
        ax.plot(k, c[meas], color="tab:blue", lw=1.0, label="applied" if is_input else "measured (plant)")
        if pred:
            ax.plot(k, c[pred], color="black", lw=0.9, label="model prediction")
        if ref:
            ax.plot(k, c[ref], color="red", ls="--", lw=1.2, label="reference")
        if limit is not None:
            ax.axhline(limit, color="red", ls=":", lw=1.2, label=f"limit {limit:g}")
            worst = v.get(meas.split("_")[0], {})
            if worst.get("count"):
                ax.text(0.99, 0.9, f"{worst['count']} cycles above, worst {worst['worst']:.4g}",
                        transform=ax.transAxes, ha="right", va="top", fontsize=8, color="red")
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
        if i <= 4:  # the actuator panels below share the first one's legend
            ax.legend(loc="upper left", fontsize=7, ncol=4)
    axes[-1].set_xlabel("cycle")
    axes[0].set_title(title, fontsize=9)
    fig.tight_layout()
    fig3 = out / "fig3_tracking.png"
    fig.savefig(fig3, dpi=110)
    plt.close(fig)

    # ---- Fig. 4: LSTM states (the state x(k) each solve starts from)
    # state columns are c0.., h0.. (one LSTM layer) or l0_c0.., l0_h0.. (several)
    cell = [h for h in c if re.fullmatch(r"(l\d+_)?c\d+", h)]
    hidden = [h for h in c if re.fullmatch(r"(l\d+_)?h\d+", h)]
    fig, ax = plt.subplots(figsize=(9, 4))
    for i, name in enumerate(cell):
        ax.plot(k, c[name], color="black", lw=0.9, label="cell states c" if i == 0 else None)
    for i, name in enumerate(hidden):
        ax.plot(k, c[name], color="tab:blue", lw=0.9, label="hidden states h" if i == 0 else None)
    ax.set_xlabel("cycle")
    ax.set_ylabel("LSTM state [-]")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper right", fontsize=8)
    ax.set_title("LSTM cell (black) and hidden (blue) states of the observer" +
                 ("" if trained else " - spec UNTRAINED"), fontsize=9)
    fig.tight_layout()
    fig4 = out / "fig4_lstm_states.png"
    fig.savefig(fig4, dpi=110)
    plt.close(fig)

    if not all(math.isfinite(x) for x in c["imep_bar"]):
        print("plot_closed_loop: warning: non-finite IMEP values in the run", file=sys.stderr)
    print(f"wrote {fig3} and {fig4}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
