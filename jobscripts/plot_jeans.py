#!/usr/bin/python3
"""Draws the Jeans mode's amplitude A(t) of runs of inputs/jeans.yml against linear theory, as PNG.

usage: jobscripts/plot_jeans.py RUN_DIR [RUN_DIR ...] [-o OUT.png]

Each RUN_DIR holds the snapshots of a run of the `jeans` generator (write them often, e.g.
-P Snapshots:delta_time:0.02). A = 2 sum m cos(k x) / M, k = 2 pi / L: the amplitude of the density
mode rho = rho0 (1 + A cos kx) to first order (the displacement -A/k sin(k x0) gives it). Linear
theory (Jeans 1902; Binney & Tremaine 2008, sec. 5.1), from the run's own parameters (G, the box,
rho0 = M / L^3, SPH:isothermal_sound_speed): omega^2 = c_s^2 k^2 - 4 pi G rho0, A0 cos(omega t)
for omega^2 > 0, A0 cosh(gamma t), gamma^2 = -omega^2, otherwise. The script prints each run's
fitted rate next to the theory's.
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


def amplitudes(run):
    times, amps, params = [], [], None
    for path in sorted(glob.glob(os.path.join(run, "snapshot_*.hdf5"))):
        snap = banyan.Snapshot(path)
        x, m = snap.gas["Coordinates"][:, 0], snap.gas["Masses"]
        box = snap.box[0]
        times.append(snap.time)
        amps.append(2 * np.sum(m * np.cos(2 * np.pi * x / box)) / np.sum(m))
        if params is None:
            params = {"G": snap.parameter("PhysicalConstants:G"), "cs": snap.parameter("SPH:isothermal_sound_speed"),
                      "box": box, "rho0": float(np.sum(m)) / box**3}
    return np.array(times), np.array(amps), params


def theory(params):
    k = 2 * np.pi / params["box"]
    w2 = params["cs"] ** 2 * k * k - 4 * np.pi * params["G"] * params["rho0"]
    return w2, np.sqrt(abs(w2))


def fit_rate(t, a, oscillating):
    rates = np.linspace(0.05, 20, 40000)
    best, best_res = rates[0], np.inf
    for r in rates:
        f = np.cos(r * t) if oscillating else np.cosh(r * t)
        res = np.sum(a * a) - np.sum(a * f) ** 2 / np.sum(f * f)
        if res < best_res:
            best, best_res = r, res
    return best


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("runs", nargs="+")
    ap.add_argument("-o", "--output", default="jeans.png")
    args = ap.parse_args()
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for run in args.runs:
        t, a, params = amplitudes(run)
        if params is None:
            sys.exit(f"{run}: no snapshots")
        w2, rate = theory(params)
        oscillating = w2 > 0
        fitted = fit_rate(t, a, oscillating)
        kind = "omega" if oscillating else "gamma"
        print(f"{run}: c_s = {params['cs']:g}, {kind} fitted {fitted:.4f}, theory {rate:.4f} "
              f"({100 * (fitted / rate - 1):+.1f} %)")
        line, = ax.plot(t, a / a[0], "o", ms=3, label=f"{os.path.basename(os.path.normpath(run))}: {kind} {fitted:.3f}")
        tt = np.linspace(0, t[-1], 400)
        ax.plot(tt, np.cos(rate * tt) if oscillating else np.cosh(rate * tt), "-", color=line.get_color(), lw=1,
                label=f"linear theory: {kind} {rate:.3f}")
    ax.set_xlabel("t")
    ax.set_ylabel("A(t) / A(0)")
    ax.set_title("Jeans instability, periodic TreePM + SPH")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(args.output, dpi=110)
    print("wrote", args.output)


if __name__ == "__main__":
    main()
