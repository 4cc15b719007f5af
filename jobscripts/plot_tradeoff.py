#!/usr/bin/python3
"""Draws a `banyan tradeoff` sweep: each error against wall time, the Pareto front marked.

usage: jobscripts/plot_tradeoff.py DIR/tradeoff.csv [--error COLUMN] [--cost wall_s|cpu_s] [-o OUT.png]
                                   [--title TEXT]

One panel per error column that has a finite value on at least one setting (acc_err_p99,
energy_drift, l1_rho, l1_v, kh_mode_err, ref_l1_rho, ref_l1_pos), log-log against the cost (wall_s, or cpu_s). Each point is a
setting, labelled with its values of the varied keys; the line joins the settings no other
setting beats in both cost and that error (the Pareto front, computed here per panel). The
reference run is the star (drawn at its cost; on the reference-based errors, where it is 0 by
definition, at the bottom of the panel). --error puts that column's panel first.
"""
import argparse
import csv
import math
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.ticker import FuncFormatter  # noqa: E402

COLUMNS = ["acc_err_p99", "energy_drift", "l1_rho", "l1_v", "kh_mode_err", "ref_l1_rho", "ref_l1_pos"]
FIXED = {"index", "status", "wall_s", "cpu_s", "steps", "updates", "us_per_update", "peak_rss_mib", "particle_mib",
         "acc_err_median", "acc_err_p99", "acc_err_max", "energy_drift", "energy_drift_end", "l1_rho", "l1_v", "kh_mode",
         "kh_mode_err", "ref_l1_rho", "ref_l1_pos", "pareto", "overrides"}


def num(s):
    try:
        x = float(s)
    except (TypeError, ValueError):
        return math.nan
    return x


def pareto(points):
    """Indices of the points (cost, error) that no other point dominates."""
    out = []
    for i, (c, e) in enumerate(points):
        if not (math.isfinite(c) and math.isfinite(e)):
            continue
        dominated = any(j != i and math.isfinite(c2) and math.isfinite(e2) and c2 <= c and e2 <= e and (c2 < c or e2 < e)
                        for j, (c2, e2) in enumerate(points))
        if not dominated:
            out.append(i)
    return sorted(out, key=lambda i: points[i][0])


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("csv")
    p.add_argument("--error", default=None, help="column whose panel comes first")
    p.add_argument("--cost", default="wall_s", choices=["wall_s", "cpu_s"])
    p.add_argument("-o", "--output", default=None)
    p.add_argument("--title", default=None)
    a = p.parse_args()
    with open(a.csv, newline="") as f:
        rows = list(csv.DictReader(f))
    if not rows:
        sys.exit(f"{a.csv}: no rows")
    knobs = [k for k in rows[0].keys() if k not in FIXED]
    ref = [r for r in rows if r["index"] == "reference"]
    grid = [r for r in rows if r["index"] != "reference" and r["status"] == "ok"]
    cols = [c for c in COLUMNS if any(math.isfinite(num(r[c])) and num(r[c]) > 0 for r in grid)]
    if a.error in cols:
        cols.remove(a.error)
        cols.insert(0, a.error)
    if not cols:
        sys.exit(f"{a.csv}: no finite errors to draw")
    ncol = min(3, len(cols))
    nrow = (len(cols) + ncol - 1) // ncol
    fig, axs = plt.subplots(nrow, ncol, figsize=(5.2 * ncol, 4.2 * nrow), squeeze=False)

    def label(r):
        return ", ".join(r[k] for k in knobs)

    for ax, col in zip(axs.flat, cols):
        pts = [(num(r[a.cost]), num(r[col])) for r in grid]
        pts = [(c, e if e > 0 else math.nan) for c, e in pts]
        ax.plot([c for c, _ in pts], [e for _, e in pts], "o", color="tab:blue", ms=5, alpha=0.7)
        for r, (c, e) in zip(grid, pts):
            if math.isfinite(c) and math.isfinite(e):
                ax.annotate(label(r), (c, e), fontsize=6, xytext=(3, 3), textcoords="offset points")
        front = pareto(pts)
        ax.plot([pts[i][0] for i in front], [pts[i][1] for i in front], "-", color="tab:red", lw=1.5,
                label="Pareto front")
        ax.plot([pts[i][0] for i in front], [pts[i][1] for i in front], "o", mfc="none", mec="tab:red", ms=9)
        finite = [e for _, e in pts if math.isfinite(e)]
        for r in ref:
            e = num(r[col])
            y = e if math.isfinite(e) and e > 0 else (min(finite) / 3 if finite else math.nan)
            ax.plot([num(r[a.cost])], [y], "*", color="k", ms=12,
                    label="reference" + ("" if math.isfinite(e) and e > 0 else " (error 0)"))
        ax.set_xscale("log")
        ax.set_yscale("log")
        plain = FuncFormatter(lambda x, _: f"{x:g}")
        ax.xaxis.set_major_formatter(plain)
        ax.xaxis.set_minor_formatter(plain)
        ax.tick_params(axis="x", which="minor", labelsize=7)
        ax.set_xlabel("wall time [s]" if a.cost == "wall_s" else "CPU time [s]")
        ax.set_ylabel(col)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
    for ax in list(axs.flat)[len(cols):]:
        ax.set_visible(False)
    name = os.path.basename(os.path.dirname(os.path.abspath(a.csv)))
    fig.suptitle(a.title or f"{name}: points labelled {', '.join(knobs)}", fontsize=10)
    fig.tight_layout()
    out = a.output or a.csv.rsplit(".", 1)[0] + ".png"
    fig.savefig(out, dpi=110)
    print(f"wrote {out}")


if __name__ == "__main__":
    sys.exit(main())
