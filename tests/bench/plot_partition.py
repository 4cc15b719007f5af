#!/usr/bin/python3
"""Draws banyan partition CSVs: edge cut fraction, bytes received per rank per step, and imbalance
against the number of ranks, one line per CSV (and per objective in it), the naive slab split dashed.

    tests/bench/plot_partition.py tests/bench/partition_evrard.csv tests/bench/partition_evrard_top64.csv \
        tests/bench/partition_clustered.csv tests/bench/partition_clustered_top64.csv --objective cut \
        -o tests/bench/partition.png
"""
import argparse
import csv
import os

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def read(path):
    """Rows of a banyan partition CSV (lines starting with # are comments)."""
    with open(path) as f:
        lines = [line for line in f if not line.startswith("#")]
    return list(csv.DictReader(lines))


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("csv", nargs="+")
    p.add_argument("--label", action="append", help="one per CSV (default: the file name)")
    p.add_argument("--objective", help="only the rows of this objective (cut or volume; default: all)")
    p.add_argument("-o", "--output", required=True)
    args = p.parse_args()

    fig, ax = plt.subplots(1, 3, figsize=(15, 4.6))
    for k, path in enumerate(args.csv):
        label = args.label[k] if args.label and k < len(args.label) else os.path.splitext(os.path.basename(path))[0]
        rows = [r for r in read(path) if int(r["ranks"]) > 1]
        if args.objective:
            rows = [r for r in rows if r.get("objective", "cut") == args.objective]
        first_colour = None
        for objective in sorted({r.get("objective", "cut") for r in rows}):
            sel = [r for r in rows if r.get("objective", "cut") == objective]
            n = [int(r["ranks"]) for r in sel]
            name = f"{label} ({objective})"
            line = ax[0].plot(n, [float(r["cut_fraction"]) for r in sel], "o-", label=name)[0]
            c = line.get_color()
            first_colour = first_colour or c
            ax[1].plot(n, [float(r["bytes_max"]) for r in sel], "o-", color=c, label=name + " max")
            ax[1].plot(n, [float(r["bytes_mean"]) for r in sel], "s:", color=c, label=name + " mean")
            ax[2].plot(n, [float(r["imbalance"]) for r in sel], "o-", color=c, label=name)
        # The slab split does not depend on the objective: once per CSV.
        sel = [r for r in rows if r.get("objective", "cut") == rows[0].get("objective", "cut")]
        n = [int(r["ranks"]) for r in sel]
        ax[0].plot(n, [float(r["slab_cut_fraction"]) for r in sel], "x--", color=first_colour, alpha=0.5,
                   label=f"{label}: slab split")
        ax[1].plot(n, [float(r["slab_bytes_max"]) for r in sel], "x--", color=first_colour, alpha=0.5,
                   label=f"{label}: slab max")
    ax[0].set_ylabel("edge cut / total edge weight")
    ax[1].set_ylabel("bytes received per rank per step")
    ax[1].set_yscale("log")
    ax[2].set_ylabel("max rank weight / mean")
    ax[2].set_yscale("log")
    for a in ax:
        a.set_xscale("log", base=2)
        a.set_xlabel("ranks")
        a.grid(True, which="both", alpha=0.3)
    ax[0].legend(fontsize=7)
    ax[1].legend(fontsize=6, ncol=2)
    ax[2].legend(fontsize=7)
    fig.suptitle("METIS partition of the top-level cells (banyan partition)")
    fig.tight_layout()
    fig.savefig(args.output, dpi=110)
    print(args.output)


if __name__ == "__main__":
    main()
