#!/usr/bin/python3
"""Draws a run's energy budget over time and a density picture of a snapshot, as PNG.

usage: jobscripts/plot.py RUN_DIR [--snapshot FILE] [--output PREFIX]
Writes PREFIX_energy.png and PREFIX_density.png (default PREFIX: RUN_DIR/plot).
"""
import argparse
import glob
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

# The banyan module of this checkout's build (jobscripts/setup.sh builds it), for its reader.
sys.path.insert(0, os.environ.get("BANYAN_PYTHONPATH", os.path.join(os.path.dirname(os.path.abspath(__file__)), "..",
                                                                    "build", "python")))
import banyan  # noqa: E402


def plot_energy(run_dir, out):
    path = os.path.join(run_dir, "statistics.csv")
    if not os.path.exists(path):
        print(f"plot.py: {path} not found, no energy plot", file=sys.stderr)
        return
    data = np.genfromtxt(path, delimiter=",", names=True)
    data = np.atleast_1d(data)
    fig, ax = plt.subplots(figsize=(6, 4))
    for key, label in (("e_kin", "kinetic"), ("e_int", "thermal"), ("e_pot", "potential"), ("e_tot", "total")):
        ax.plot(data["time"], data[key], label=label)
    ax.set_xlabel("time")
    ax.set_ylabel("energy")
    e0 = data["e_tot"][0]
    drift = (data["e_tot"][-1] - e0) / abs(e0) if e0 != 0 else float("nan")
    ax.set_title(f"energy budget (total drift {drift:.2e})")
    ax.legend()
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    print(f"wrote {out}")


def plot_density(snapshot, out):
    snap = banyan.Snapshot(snapshot)
    box, dim, time = np.array(snap.box), snap.dimension, snap.time
    species = [sp for sp in (snap.gas, snap.collisionless) if "Coordinates" in sp]
    if not species:
        print(f"plot.py: {snapshot} has no particles", file=sys.stderr)
        return
    g = species[0]
    x = g["Coordinates"]
    m = g["Masses"]
    rho = g["Density"] if "Density" in g else None
    g_h = g["SmoothingLength"] if "SmoothingLength" in g else None  # h (the reader divides out the support)
    fig, ax = plt.subplots(figsize=(5.5, 4.5))
    if dim == 1:
        y = rho if rho is not None else np.ones_like(x[:, 0])
        ax.plot(x[:, 0], y, ".", ms=2)
        ax.set_xlabel("x")
        ax.set_ylabel("density" if rho is not None else "particles")
    elif rho is not None:
        # Gas: a slice through the middle of the box, particles coloured by their SPH density.
        if dim == 3:
            z = x[:, 2]
            mid = 0.5 * (z.min() + z.max())
            h = g_h if g_h is not None else np.full(len(z), (z.max() - z.min()) / len(z) ** (1 / 3))
            sel = np.abs(z - mid) < 0.5 * np.median(h)
        else:
            sel = np.ones(len(x), dtype=bool)
        sc = ax.scatter(x[sel, 0], x[sel, 1], c=np.log10(rho[sel]), s=4 if sel.sum() < 20000 else 1,
                        cmap="magma", edgecolors="none")
        fig.colorbar(sc, ax=ax, label="log10 density")
        ax.set_aspect("equal")
        ax.set_xlabel("x")
        ax.set_ylabel("y")
    else:
        # Collisionless: mass-weighted projection along z on a grid.
        lo = x[:, :2].min(axis=0)
        hi = x[:, :2].max(axis=0)
        bins = max(16, int(np.sqrt(len(x)) / 2))
        img, xe, ye = np.histogram2d(x[:, 0], x[:, 1], bins=bins, range=[[lo[0], hi[0]], [lo[1], hi[1]]], weights=m)
        img = img.T / ((xe[1] - xe[0]) * (ye[1] - ye[0]))
        floor = img[img > 0].min() if (img > 0).any() else 1e-30
        im = ax.imshow(np.log10(np.maximum(img, floor)), origin="lower", extent=[lo[0], hi[0], lo[1], hi[1]],
                       cmap="magma")
        fig.colorbar(im, ax=ax, label="log10 projected density")
        ax.set_xlabel("x")
        ax.set_ylabel("y")
    ax.set_title(f"{os.path.basename(snapshot)}  t = {time:.4g}")
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    print(f"wrote {out}")


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("run_dir")
    p.add_argument("--snapshot", help="snapshot to draw (default: the last one)")
    p.add_argument("--output", help="output prefix (default RUN_DIR/plot)")
    a = p.parse_args()
    prefix = a.output or os.path.join(a.run_dir, "plot")
    plot_energy(a.run_dir, prefix + "_energy.png")
    snap = a.snapshot
    if snap is None:
        snaps = sorted(glob.glob(os.path.join(a.run_dir, "*_[0-9][0-9][0-9][0-9].hdf5")))
        snap = snaps[-1] if snaps else None
    if snap:
        plot_density(snap, prefix + "_density.png")
    else:
        print("plot.py: no snapshot found", file=sys.stderr)


if __name__ == "__main__":
    main()
