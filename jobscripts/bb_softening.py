#!/usr/bin/python3
"""The Boss-Bodenheimer cloud (inputs/boss_bodenheimer.yml) with fixed and with adaptive gas
softening at the same particle number: every 0.05 time units from 1.0 to --end (t_ff = 1.07) the
peak density and whether the cloud has fragmented into two condensations, by the criterion of
tests/gravity/test_collapse.cpp: the peak density past the barotropic critical density 1e-14
g/cm^3 (before the collapse the densest gas simply lies at the two ends of the m = 2 perturbed
cloud), and the densest 1 % split by the sign of their projection on their principal axis in
the x-y plane into groups of at least 30 % each, centroids at least 4 fixed softening lengths
(2e15 cm) from the centre of mass and opposite (cosine < -0.8), none of them within one
softening length of the centre. Writes tests/bench/boss_bodenheimer_softening.csv.

    PYTHONPATH=build/python jobscripts/bb_softening.py [--n 20000] [--end 1.6] [--threads 2]
        [--softening both|fixed|adaptive] [--csv FILE]
"""

import argparse
import csv
import os

import numpy as np

import banyan

RHO_UNIT = 1.98840987e33 / 1e48  # Msun / (1e16 cm)^3 in g/cm^3
SOFTENING = 0.05  # Gravity:softening_length of the scene (5e14 cm)


def condensations(x, m, rho, k):
    """(two condensations?, their distances from the centre of mass, cosine) of the k densest."""
    com = (x * m[:, None]).sum(axis=0) / m.sum()
    top = np.argsort(-rho)[:k]
    d = x[top, :2] - com[:2]
    sxx, sxy, syy = (d[:, 0] ** 2).sum(), (d[:, 0] * d[:, 1]).sum(), (d[:, 1] ** 2).sum()
    angle = 0.5 * np.arctan2(2 * sxy, sxx - syy)
    side = d @ np.array([np.cos(angle), np.sin(angle)]) > 0
    if side.all() or not side.any():
        return False, 0.0, 0.0, 1.0
    c_pos, c_neg = d[side].mean(axis=0), d[~side].mean(axis=0)
    r_pos, r_neg = np.hypot(*c_pos), np.hypot(*c_neg)
    cosine = float(c_pos @ c_neg / (r_pos * r_neg))
    r_min = np.hypot(d[:, 0], d[:, 1]).min()
    two = (side.sum() >= 0.3 * k and (~side).sum() >= 0.3 * k and min(r_pos, r_neg) > 4 * SOFTENING
           and cosine < -0.8 and r_min > SOFTENING)
    return bool(two), float(r_pos), float(r_neg), cosine


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--n", type=int, default=20000)
    p.add_argument("--end", type=float, default=1.6)
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--output", default="runs/bb_softening")
    p.add_argument("--softening", choices=["both", "fixed", "adaptive"], default="both")
    p.add_argument("--csv", default=None, help="output table (default tests/bench/boss_bodenheimer_softening.csv)")
    a = p.parse_args()
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    rows = []
    modes = {"both": (False, True), "fixed": (False,), "adaptive": (True,)}[a.softening]
    for adaptive in modes:
        scene = banyan.Scene.load(os.path.join(root, "inputs", "boss_bodenheimer.yml"),
                                  overrides={"InitialConditions:n": str(a.n),
                                             "TimeIntegration:time_end": str(a.end),
                                             "Snapshots:delta_time": "1e300",
                                             "Restarts:enable": "false",
                                             "Gravity:adaptive_softening": "true" if adaptive else "false"})
        sim = banyan.Simulation(scene, threads=a.threads,
                                output=os.path.join(a.output, "adaptive" if adaptive else "fixed"))
        first = None
        for t in np.arange(1.0, a.end + 1e-9, 0.05):
            sim.run(until=float(t), synchronise=True)
            x = np.array(sim.gas["Coordinates"])
            m = np.array(sim.gas["Masses"])
            rho = np.array(sim.gas["Density"])
            h = np.array(sim.gas["SmoothingLength"])
            two, r_pos, r_neg, cosine = condensations(x, m, rho, max(1, a.n // 100))
            two = two and rho.max() * RHO_UNIT > 1e-14
            if two and first is None:
                first = sim.time
            row = {"softening": "adaptive" if adaptive else "fixed", "time": f"{sim.time:.4f}",
                   "steps": sim.steps, "rho_max_cgs": f"{rho.max() * RHO_UNIT:.4e}",
                   "h_min": f"{h.min():.4e}", "two_condensations": int(two),
                   "r_pos": f"{r_pos:.4f}", "r_neg": f"{r_neg:.4f}", "cosine": f"{cosine:.3f}"}
            rows.append(row)
            print(row, flush=True)
        print(("adaptive" if adaptive else "fixed") + " softening: two condensations first at t =",
              first, flush=True)
    out = a.csv or os.path.join(root, "tests", "bench", "boss_bodenheimer_softening.csv")
    with open(out, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0].keys()))
        w.writeheader()
        w.writerows(rows)
    print("wrote", out)


if __name__ == "__main__":
    main()
