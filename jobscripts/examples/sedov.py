#!/usr/bin/python3
"""A Sedov-Taylor blast set up and driven from Python: the scene's cold lattice, the blast's
energy put in from Python before the first step (as the scene's generator does it), the run,
the density read as a NumPy view, and its radial profile drawn against the Sedov-Taylor solution
(Landau & Lifshitz, eqs. 106.6-106.9) into a PNG.

    PYTHONPATH=build/python jobscripts/examples/sedov.py [--n 16] [--time 0.05] [--output runs/sedov_py]
"""

import argparse
import os
import sys

import numpy as np

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

import banyan

here = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(here))
from plot_profiles import sedov  # noqa: E402  (the solution jobscripts/plot_profiles.py draws)


def put_blast(sim, n, energy=1.0):
    """The blast energy into the particles within 2 lattice spacings of the box centre, weighted
    by the cubic spline's shape of r / R (what src/ics/sedov.cpp does, in the same order of
    operations, the weights summed one after the other: the same bits)."""
    x = np.array(sim.gas["Coordinates"])
    m = np.array(sim.gas["Masses"])
    u = sim.gas["InternalEnergy"]  # writable before the first step
    d = x - 0.5 * np.array(sim.box)
    r = np.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1] + d[:, 2] * d[:, 2])
    q = r / (2 * (1.0 / n))
    w = np.where(q < 0.5, 1 - 6 * q * q + 6 * q * q * q, np.where(q < 1, 2 * (1 - q) * (1 - q) * (1 - q), 0.0))
    u[:] = u + energy * w / (np.cumsum(w)[-1] * m)


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--n", type=int, default=16, help="particles per side")
    p.add_argument("--time", type=float, default=0.05)
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--output", default="runs/sedov_py")
    a = p.parse_args()

    root = os.path.dirname(os.path.dirname(here))
    # The lattice without the generator's blast (energy 0); the blast from here.
    scene = banyan.Scene.load(os.path.join(root, "inputs", "sedov_3d.yml"),
                              overrides={"InitialConditions:n": a.n, "TimeIntegration:time_end": a.time,
                                         "InitialConditions:energy": 0})
    sim = banyan.Simulation(scene, threads=a.threads, output=a.output)
    put_blast(sim, a.n, energy=1.0)
    sim.run()
    stats = sim.statistics()
    print(f"t = {sim.time:g} after {sim.steps} steps; energy {stats['e_tot']:.6f}")

    # The views: the engine's own arrays (no copy).
    x, rho = sim.gas["Coordinates"], sim.gas["Density"]
    centre = 0.5 * np.array(sim.box)
    r = np.linalg.norm(x - centre, axis=1)
    gamma = float(scene.get("SPH", "gamma"))
    xx, G, xi0 = sedov(gamma)
    R = xi0 * sim.time ** 0.4  # E = rho0 = 1 in the scene
    peak = r[np.argmax(rho)]
    print(f"Sedov-Taylor shock radius {R:.4f}; densest particle at r = {peak:.4f} ({peak / R:.3f} R)")

    fig, ax = plt.subplots(figsize=(6, 4.2))
    ax.plot(r, rho, ".", ms=3, alpha=0.5, label=f"Banyan, {a.n}$^3$ (from Python)")
    ax.plot(np.concatenate([xx * R, [R, 1.5 * R]]), np.concatenate([G, [1, 1]]), "k-", label="Sedov-Taylor")
    ax.set_xlim(0, 1.5 * R)
    ax.set_xlabel("r")
    ax.set_ylabel("density")
    ax.set_title(f"t = {sim.time:g}")
    ax.legend()
    out = os.path.join(a.output, "sedov_profile.png")
    fig.savefig(out, dpi=120, bbox_inches="tight")
    print("wrote", out)


if __name__ == "__main__":
    main()
