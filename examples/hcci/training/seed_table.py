#!/usr/bin/python3
"""The five-seed table of docs/hcci.md from the output folder of five_seeds.sh.

    /usr/bin/python3 seed_table.py OUT [--committed-dir DIR]

OUT holds report_seedK.json (train.py --report) and netK/mmS/ (hcci_closed_loop --all-mismatch --seed S
--out ...) for K = 0..4 and S = 1..3; --committed-dir names a folder with mm1..mm3 of the committed spec.
Prints a Markdown table (the nominal columns: the nominal case at plant seed 1; the model one-step
RMSE is the network's error on the cycles of that closed loop) and what the rule of docs/hcci.md
decides: the new network with the most goals met over the 48 runs (ties: the lower validation loss)
replaces the committed one if it meets at least as many.
"""
import argparse
import json
import os
import sys


def closed_loop(dirs):
    goals, nox, mis = [], 0, 0
    for d in dirs:
        with open(os.path.join(d, "mismatch_summary.json")) as f:
            m = json.load(f)
        goals.append(m["goals_met"])
        for c in m["cases"].values():
            nox += c["violations"]["nox"]["count"]
            mis += c["misfire_cycles"]
    with open(os.path.join(dirs[0], "nominal", "summary.json")) as f:
        nom = json.load(f)
    return goals, nox, mis, nom


def row(label, epochs, val, cl):
    goals, nox, mis, nom = cl
    one = nom["model_one_step_rmse"]
    return (f"| {label} | {epochs} | {val} | {nom['imep_rmse_bar']:.3f} / {nom['ca50_rmse_cad']:.2f}, "
            f"{nom['violations']['nox']['count']}, {nom['misfire_cycles']} | "
            f"{one['imep_bar']:.3f} / {one['ca50_cad']:.2f} | "
            f"{' / '.join(str(g) for g in goals)} ({sum(goals)}) | {nox} / {mis} |")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("out")
    ap.add_argument("--committed-dir")
    ap.add_argument("--seeds", default="0,1,2,3,4")
    a = ap.parse_args()
    print("| network | epochs (best) | validation loss | nominal, plant seed 1: IMEP / CA50 RMSE, NOx > 300, "
          "misfires | model one-step RMSE in that loop: IMEP / CA50 | 16 cases: goals met at plant seeds 1 / 2 / 3 (of 48) | 48 runs: NOx cycles > 300 / "
          "misfire cycles |")
    print("|---|---|---|---|---|---|---|")
    ranked = []
    for k in (int(s) for s in a.seeds.split(",")):
        rep_path = os.path.join(a.out, f"report_seed{k}.json")
        dirs = [os.path.join(a.out, f"net{k}", f"mm{s}") for s in (1, 2, 3)]
        if not os.path.exists(rep_path) or not all(os.path.exists(os.path.join(d, "mismatch_summary.json"))
                                                   for d in dirs):
            print(f"| training seed {k} | (missing) | | | | | |")
            continue
        with open(rep_path) as f:
            t = json.load(f)["training"]
        cl = closed_loop(dirs)
        cut = " (cut)" if t["stopped_by_time_limit"] or t["schedule_shortened_to_fit_time"] else ""
        print(row(f"training seed {k}", f"{t['epochs_run']} ({t['best_epoch']}){cut}", f"{t['best_val_loss']:.4f}", cl))
        ranked.append((-sum(cl[0]), t["best_val_loss"], k))
    committed = None
    if a.committed_dir:
        cl = closed_loop([os.path.join(a.committed_dir, f"mm{s}") for s in (1, 2, 3)])
        print(row("committed (specs/hcci.json)", "", "", cl))
        committed = sum(cl[0])
    if ranked:
        g, v, k = min(ranked)
        best = f"training seed {k} ({-g} of 48 goals, validation loss {v:.4f})"
        if committed is None:
            print(f"\nbest by the rule: {best}")
        elif -g >= committed:  # the committed network is kept only while no new one does as well
            print(f"\nby the rule: {best} replaces the committed network ({committed} of 48)")
        else:
            print(f"\nby the rule: the committed network stays ({committed} of 48); closest: {best}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
