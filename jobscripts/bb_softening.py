#!/usr/bin/python3
"""The Boss-Bodenheimer cloud (inputs/boss_bodenheimer.yml) with fixed and with adaptive gas
softening at the same particle number: every --every time units from --start to --end (t_ff =
1.07) the peak density and whether the cloud has fragmented into two condensations, by the
criterion of tests/gravity/test_collapse.cpp and a density contrast (condensations()): the peak
density past 1e-14 g/cm^3 (before the collapse the densest gas simply lies at the two ends of
the m = 2 perturbed cloud), the densest 1 % split by the sign of their projection on their
principal axis in the x-y plane into groups of at least 30 % each, centroids at least 4 fixed
softening lengths (2e15 cm) from the centre of mass and opposite (cosine < -0.8), none of them
within one softening length of the centre, and each group's peak at least 10 times the densest
gas within 1e15 cm of the centre. Writes tests/bench/boss_bodenheimer_softening.csv (or --csv).

--critical-density sets the barotropic EOS's critical density in g/cm^3 (the scene's is 1e-14;
the published test is isothermal, and 1e-12 keeps it isothermal through the fragmentation while
still letting the run go on). --snapshots DIR analyses the snapshots of a run made with
`banyan run` (with the same criterion) instead of running one.

    PYTHONPATH=build/python jobscripts/bb_softening.py [--n 20000] [--start 1.0] [--every 0.05]
        [--end 1.6] [--threads 2] [--softening both|fixed|adaptive] [--critical-density 1e-14]
        [--csv FILE]
    jobscripts/bb_softening.py --snapshots DIR --softening fixed|adaptive [--critical-density X]
        [--csv FILE]
"""

import argparse
import csv
import os

import numpy as np

RHO_UNIT = 1.98840987e33 / 1e48  # Msun / (1e16 cm)^3 in g/cm^3
SOFTENING = 0.05  # Gravity:softening_length of the scene (5e14 cm)


def condensations(x, m, rho, k):
    """(two condensations?, their distances from the centre of mass, cosine, contrast) of the k
    densest. The contrast is the lower of the two groups' peak densities over the largest density
    within 2 fixed softening lengths (1e15 cm) of the centre of mass: the ends of a bar are
    density maxima before they are condensations, and the bar's middle may still collapse onto
    the centre; two condensations need it at least 10 (a decade of density between them)."""
    com = (x * m[:, None]).sum(axis=0) / m.sum()
    top = np.argsort(-rho)[:k]
    d = x[top, :2] - com[:2]
    sxx, sxy, syy = (d[:, 0] ** 2).sum(), (d[:, 0] * d[:, 1]).sum(), (d[:, 1] ** 2).sum()
    angle = 0.5 * np.arctan2(2 * sxy, sxx - syy)
    side = d @ np.array([np.cos(angle), np.sin(angle)]) > 0
    if side.all() or not side.any():
        return False, 0.0, 0.0, 1.0, 1.0
    c_pos, c_neg = d[side].mean(axis=0), d[~side].mean(axis=0)
    r_pos, r_neg = np.hypot(*c_pos), np.hypot(*c_neg)
    cosine = float(c_pos @ c_neg / (r_pos * r_neg))
    r_min = np.hypot(d[:, 0], d[:, 1]).min()
    centre = np.linalg.norm(x - com, axis=1) < 2 * SOFTENING
    rho_centre = rho[centre].max() if centre.any() else 0.0
    peak = min(rho[top][side].max(), rho[top][~side].max())
    contrast = float(peak / rho_centre) if rho_centre > 0 else float("inf")
    two = (side.sum() >= 0.3 * k and (~side).sum() >= 0.3 * k and min(r_pos, r_neg) > 4 * SOFTENING
           and cosine < -0.8 and r_min > SOFTENING and contrast >= 10)
    return bool(two), float(r_pos), float(r_neg), cosine, contrast


def row_of(label, n, critical, time, steps, x, m, rho, h):
    """One row of the table: the state's peak density and its condensations."""
    two, r_pos, r_neg, cosine, contrast = condensations(x, m, rho, max(1, n // 100))
    two = two and rho.max() * RHO_UNIT > 1e-14
    return {"n": n, "softening": label, "critical_density": f"{critical:.1e}", "time": f"{time:.4f}",
            "steps": steps, "rho_max_cgs": f"{rho.max() * RHO_UNIT:.4e}", "h_min": f"{h.min():.4e}",
            "two_condensations": int(two), "r_pos": f"{r_pos:.4f}", "r_neg": f"{r_neg:.4f}",
            "cosine": f"{cosine:.3f}", "contrast": f"{contrast:.3g}"}


def from_snapshots(directory, label, critical):
    """Rows from a run's snapshots (any units: converted to the scene's, Msun and 1e16 cm)."""
    import glob
    import h5py
    rows = []
    for name in sorted(glob.glob(os.path.join(directory, "snapshot_*.hdf5")))[1:]:
        with h5py.File(name, "r") as f:
            u = f["Units"].attrs
            length = u["UnitLength_in_cm"] / 1e16
            mass = u["UnitMass_in_g"] / 1.98840987e33
            time = f["Header"].attrs["Time"] * u["UnitTime_in_s"] / 1e12
            g = f["PartType0"]
            x = g["Coordinates"][:] * length
            m = g["Masses"][:] * mass
            rho = g["Density"][:] * mass / length**3
            h = g["SmoothingLength"][:] * length
            steps = int(f["Header"].attrs["Step"]) if "Step" in f["Header"].attrs else -1
        rows.append(row_of(label, len(m), critical, time, steps, x, m, rho, h))
        print(rows[-1], flush=True)
    return rows


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--n", type=int, default=20000)
    p.add_argument("--start", type=float, default=1.0)
    p.add_argument("--every", type=float, default=0.05)
    p.add_argument("--end", type=float, default=1.6)
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--output", default="runs/bb_softening")
    p.add_argument("--softening", choices=["both", "fixed", "adaptive"], default="both")
    p.add_argument("--critical-density", type=float, default=1e-14, help="barotropic critical density, g/cm^3")
    p.add_argument("--snapshots", default=None, help="analyse this run's snapshots instead of running")
    p.add_argument("--csv", default=None, help="output table (default tests/bench/boss_bodenheimer_softening.csv)")
    a = p.parse_args()
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    rows = []
    if a.snapshots:
        if a.softening == "both":
            p.error("--snapshots needs --softening fixed or adaptive (how the run was made)")
        rows = from_snapshots(a.snapshots, a.softening, a.critical_density)
    modes = {"both": (False, True), "fixed": (False,), "adaptive": (True,)}[a.softening] if not a.snapshots else ()
    for adaptive in modes:
        import banyan
        scene = banyan.Scene.load(os.path.join(root, "inputs", "boss_bodenheimer.yml"),
                                  overrides={"InitialConditions:n": str(a.n),
                                             "TimeIntegration:time_end": str(a.end),
                                             "Snapshots:delta_time": "1e300",
                                             "Restarts:enable": "false",
                                             "SPH:barotropic_critical_density": repr(a.critical_density / RHO_UNIT),
                                             "Gravity:adaptive_softening": "true" if adaptive else "false"})
        sim = banyan.Simulation(scene, threads=a.threads,
                                output=os.path.join(a.output, "adaptive" if adaptive else "fixed"))
        first = None
        for t in np.arange(a.start, a.end + 1e-9, a.every):
            sim.run(until=float(t), synchronise=True)
            row = row_of("adaptive" if adaptive else "fixed", a.n, a.critical_density, sim.time, sim.steps,
                         np.array(sim.gas["Coordinates"]), np.array(sim.gas["Masses"]),
                         np.array(sim.gas["Density"]), np.array(sim.gas["SmoothingLength"]))
            if row["two_condensations"] and first is None:
                first = sim.time
            rows.append(row)
            print(row, flush=True)
        print(("adaptive" if adaptive else "fixed") + " softening: two condensations first at t =",
              first, flush=True)
    if not rows:
        p.error("nothing analysed")
    out = a.csv or os.path.join(root, "tests", "bench", "boss_bodenheimer_softening.csv")
    with open(out, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0].keys()))
        w.writeheader()
        w.writerows(rows)
    print("wrote", out)


if __name__ == "__main__":
    main()
