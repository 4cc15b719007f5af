#!/usr/bin/python3
"""Force error against cost of periodic self-gravity (TreePM) beside the isolated tree.

    plot_periodic_accuracy.py [CSV [PNG]]

CSV: written by `bench_periodic --csv=FILE` (default: periodic_accuracy.csv beside this script).
PNG: default periodic_accuracy.png beside the CSV. Left: the 99th percentile of |a - a_ref| /
|a_ref| (Ewald for TreePM, direct summation for the isolated tree) against the seconds of one
force computation on one thread; TreePM settings at theta 0.5 by a_smooth (lines join the mesh
sizes), theta 0.3/0.7 at mesh 128 as triangles, the isolated tree's thetas as black squares.
Right: the time of each TreePM setting split into tree build, mesh and walk.
"""
import csv
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))


def main():
    path = sys.argv[1] if len(sys.argv) > 1 else os.path.join(HERE, "periodic_accuracy.csv")
    out = sys.argv[2] if len(sys.argv) > 2 else os.path.join(os.path.dirname(path), "periodic_accuracy.png")
    rows = list(csv.DictReader(open(path)))
    for r in rows:
        for k in ("mesh", "a_smooth", "theta", "median", "p99", "max", "t_build_s", "t_mesh_s", "t_walk_s",
                  "t_total_s"):
            r[k] = float(r[k])
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(14, 5))
    iso = [r for r in rows if r["kind"] == "isolated"]
    ax.plot([r["t_total_s"] for r in iso], [r["p99"] for r in iso], "ks-", label="isolated tree (θ 0.3/0.5/0.7)")
    for r in iso:
        ax.annotate(f"θ={r['theta']:g}", (r["t_total_s"], r["p99"]), fontsize=7)
    per = [r for r in rows if r["kind"] == "periodic"]
    for a, colour in ((1.25, "tab:blue"), (2.0, "tab:orange"), (3.0, "tab:green")):
        sel = sorted((r for r in per if r["a_smooth"] == a and r["theta"] == 0.5), key=lambda r: r["mesh"])
        if not sel:
            continue
        ax.plot([r["t_total_s"] for r in sel], [r["p99"] for r in sel], "o-", color=colour,
                label=f"TreePM a_smooth {a:g}, θ 0.5 (mesh sizes)")
        for r in sel:
            ax.annotate(f"{int(r['mesh'])}³", (r["t_total_s"], r["p99"]), fontsize=7)
    th = [r for r in per if r["theta"] != 0.5]
    if th:
        ax.plot([r["t_total_s"] for r in th], [r["p99"] for r in th], "^", color="tab:purple",
                label="TreePM mesh 128, θ 0.3 / 0.7")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("seconds per force computation (1 thread)")
    ax.set_ylabel("99th percentile of |a - a_ref| / |a_ref|")
    ax.legend(fontsize=7)
    ax.grid(True, which="both", alpha=0.3)
    labels = [f"{int(r['mesh'])}/{r['a_smooth']:g}/{r['theta']:g}" for r in per]
    x = range(len(per))
    bottom = [0.0] * len(per)
    for key, colour, name in (("t_build_s", "tab:gray", "tree build"), ("t_mesh_s", "tab:red", "mesh"),
                              ("t_walk_s", "tab:blue", "walk")):
        vals = [r[key] for r in per]
        bx.bar(x, vals, bottom=bottom, color=colour, label=name)
        bottom = [b + v for b, v in zip(bottom, vals)]
    bx.set_xticks(list(x))
    bx.set_xticklabels(labels, rotation=60, fontsize=7)
    bx.set_xlabel("mesh / a_smooth / θ")
    bx.set_ylabel("seconds (1 thread)")
    bx.legend(fontsize=8)
    fig.suptitle("Periodic clustered box (bench_periodic): TreePM against Ewald, isolated tree against direct sum")
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    print("wrote", out)


if __name__ == "__main__":
    main()
