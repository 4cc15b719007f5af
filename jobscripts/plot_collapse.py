#!/usr/bin/python3
"""Density of a collapsing cloud in the rotation plane (the Boss-Bodenheimer scene).

    plot_collapse.py RUN_DIR [SNAPSHOT_INDEX] [PNG] [HALF_WIDTH_1E16CM]

Mean density of the particles within |z - z_com| < 3e15 cm on a 150 x 150 grid about the centre
of mass, from a Banyan snapshot (GADGET units: positions in kpc, densities in 1e10 Msun/kpc^3,
as /Units states), in g/cm^3; t in free-fall times of the initial cloud (1.07e12 s).
"""
import glob
import os
import sys

import matplotlib
import numpy as np

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

# The banyan module of this checkout's build (jobscripts/setup.sh builds it), for its reader.
sys.path.insert(0, os.environ.get("BANYAN_PYTHONPATH", os.path.join(os.path.dirname(os.path.abspath(__file__)), "..",
                                                                    "build", "python")))
import banyan  # noqa: E402

run = sys.argv[1]
snaps = sorted(glob.glob(run + "/snapshot_*.hdf5"))
snap = snaps[int(sys.argv[2])] if len(sys.argv) > 2 else snaps[-1]
out = sys.argv[3] if len(sys.argv) > 3 else run + "/collapse_density.png"
half = float(sys.argv[4]) if len(sys.argv) > 4 else 0.6
T_FF = 1.07e12

s = banyan.Snapshot(snap)
length = s.units["UnitLength_in_cm"]
density = s.units["UnitMass_in_g"] / length**3
x = s.gas["Coordinates"] * length / 1e16
rho = s.gas["Density"] * density
m = s.gas["Masses"]
t = s.time * s.units["UnitTime_in_s"] / T_FF

com = (x * m[:, None]).sum(0) / m.sum()
sel = np.abs(x[:, 2] - com[2]) < 0.3
rng = [[-half, half], [-half, half]]
wsum, xe, ye = np.histogram2d(x[sel, 0] - com[0], x[sel, 1] - com[1], bins=150, range=rng, weights=rho[sel])
count, _, _ = np.histogram2d(x[sel, 0] - com[0], x[sel, 1] - com[1], bins=150, range=rng)
with np.errstate(invalid="ignore", divide="ignore"):
    image = np.where(count > 0, wsum / np.maximum(count, 1), np.nan)
plt.figure(figsize=(6, 5))
plt.imshow(np.log10(image.T), origin="lower", extent=[-half, half, -half, half], cmap="inferno")
plt.colorbar(label="log10 mean density [g/cm$^3$], |z| < 3e15 cm")
plt.xlabel("x [1e16 cm]")
plt.ylabel("y [1e16 cm]")
plt.title("Boss-Bodenheimer, %d particles, t = %.2f t_ff, max %.2g g/cm$^3$" % (len(rho), t, rho.max()))
plt.savefig(out, dpi=110, bbox_inches="tight")
print(out)
