#!/usr/bin/python3
"""Checks the pictures yt 4.1 makes of Banyan's snapshots, not only that it opens them.

1. A uniform lattice (a scene's ambient medium at t = 0, e.g. sedov_3d.yml's): the projection
   of ("gas", "density") along z is uniform to TOLERANCE and its mean is mass / side^2. yt's
   GADGET-HDF5 frontend takes SmoothingLength for the kernel's support radius; with SWIFT's h
   instead the projection shows the lattice (column density 0.71..1.30 of its mean at 32^3).
   The slice of the density is reported.
2. Both snapshots: the total mass yt reports equals the sum of the file's Masses.
3. An open-boundary snapshot (e.g. evrard.yml's) loaded with bounding_box = the box is not
   periodic (yt takes every GADGET box as periodic otherwise) and projects its whole mass; the
   README's example (SlicePlot and ProjectionPlot saved as PNG) runs on it.

Usage: yt_projection.py LATTICE_SNAPSHOT OPEN_SNAPSHOT [TOLERANCE (default 0.01)]
Prints the measured figures and "yt_projection: OK"; exits 0 when every check passes.
"""
import sys

import h5py
import numpy as np
import yt

PIXELS = 256


def check(condition, what):
    if not condition:
        print("yt_projection: FAILED:", what)
        sys.exit(1)


def file_mass_g(path, ds):
    """Sum of every species' Masses, in g (the file is in yt's code units)."""
    with h5py.File(path, "r") as f:
        total = sum(float(f[g]["Masses"][:].sum()) for g in f if g.startswith("PartType"))
    return total * float(ds.mass_unit.in_cgs())


def check_mass(path, ds):
    yt_mass = float(ds.all_data().quantities.total_quantity(("all", "particle_mass")).in_cgs())
    mass = file_mass_g(path, ds)
    print(f"yt_projection: {path}: total mass yt {yt_mass:.15e} g, file {mass:.15e} g, "
          f"relative difference {abs(yt_mass / mass - 1):.1e}")
    check(abs(yt_mass / mass - 1) < 1e-12, "total mass")


def check_lattice(path, tolerance):
    ds = yt.load(path)
    check(type(ds).__name__ == "GadgetHDF5Dataset", f"frontend {type(ds).__name__}")
    with h5py.File(path, "r") as f:
        side = float(np.ravel(f["Header"].attrs["BoxSize"])[0])
        n = int(f["Header"].attrs["NumPart_ThisFile"][0])
    # Buffers without plots: matplotlib cannot draw the colour bar of a uniform slice.
    width = ds.domain_width[0]
    prj = ds.proj(("gas", "density"), "z").to_frb(width, (PIXELS, PIXELS))
    slc = ds.slice("z", ds.domain_center[2]).to_frb(width, (PIXELS, PIXELS))
    column = np.asarray(prj["gas", "density"].in_cgs())
    expected = file_mass_g(path, ds) / float((side * ds.length_unit).in_cgs()) ** 2
    spread = column.max() / column.mean() - 1, 1 - column.min() / column.mean()
    rms = column.std() / column.mean()
    print(f"yt_projection: {path}: {n} particles; projected density {column.min():.6g} .. {column.max():.6g} "
          f"g/cm^2 (mean {column.mean():.6g}, mass / side^2 {expected:.6g}): {100 * max(spread):.3f} % "
          f"largest deviation from the mean, rms {100 * rms:.3f} %")
    sliced = np.asarray(slc["gas", "density"].in_cgs())
    print(f"yt_projection: slice density {sliced.min():.6g} .. {sliced.max():.6g} g/cm^3 "
          f"({100 * (sliced.max() - sliced.min()) / sliced.mean():.2f} % peak to peak)")
    check(max(spread) < tolerance, f"projection not uniform to {tolerance}")
    check(abs(column.mean() / expected - 1) < tolerance, "mean column density != mass / side^2")
    check_mass(path, ds)


def check_open(path):
    with h5py.File(path, "r") as f:
        side = float(np.ravel(f["Header"].attrs["BoxSize"])[0])
    plain = yt.load(path)
    print(f"yt_projection: {path}: plain yt.load periodicity {plain.periodicity}")
    ds = yt.load(path, bounding_box=[[0, side]] * 3)
    print(f"yt_projection: with bounding_box=[[0, {side:g}]] * 3: periodicity {ds.periodicity}")
    check(ds.periodicity == (False, False, False), "bounding_box did not make the box open")
    check_mass(path, ds)
    # The README's example, in the output folder: a slice and a projection saved as PNG.
    stem = path[: -len(".hdf5")]
    yt.SlicePlot(ds, "z", ("gas", "density")).save(stem + "_slice.png")
    prj = yt.ProjectionPlot(ds, "z", ("gas", "density"), buff_size=(PIXELS, PIXELS))
    prj.save(stem + "_projection.png")
    frb = prj.frb
    column = np.asarray(frb["gas", "density"].in_cgs())
    pixel = float(((frb.bounds[1] - frb.bounds[0]) * (frb.bounds[3] - frb.bounds[2])).in_cgs()) / PIXELS**2
    projected = column.sum() * pixel
    mass = file_mass_g(path, ds)
    print(f"yt_projection: projected mass {projected:.6e} g of {mass:.6e} g "
          f"({100 * abs(projected / mass - 1):.2f} % off)")
    check(abs(projected / mass - 1) < 0.02, "the projection of the open scene lost mass")


def main(lattice, open_scene, tolerance):
    yt.set_log_level(40)
    check_lattice(lattice, tolerance)
    check_open(open_scene)
    print("yt_projection: OK")


if __name__ == "__main__":
    a = sys.argv
    main(a[1], a[2], float(a[3]) if len(a) > 3 else 0.01)
