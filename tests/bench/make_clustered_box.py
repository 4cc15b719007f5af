#!/usr/bin/python3
"""A clustered periodic box of gas (or collisionless particles) as SWIFT/GADGET HDF5 initial
conditions, for banyan partition and banyan tradeoff.

A uniform background (--background, default 30 % of the particles) plus Plummer clumps arranged
hierarchically: --groups groups at uniform random positions, each holding --clumps clumps whose
centres are Plummer-distributed about the group (scale --group-scale), clump masses from
dN/dM ~ M^-2 over a decade, each clump a Plummer sphere (Plummer 1911) of scale
--clump-scale (M / M_mean)^(1/3), truncated at 10 scales. All wrapped into the unit box.
Equal-mass particles, at rest, u = 1 (the partition reads only positions and smoothing lengths).
SmoothingLength: eta times the mean spacing at the 32nd-neighbour density,
h = eta r_32 (4 pi / (3 32))^(1/3) (periodic k-d tree from scipy when it is installed, else the
density of a 128^3 grid).

    tests/bench/make_clustered_box.py -n 10000000 -o /tmp/clustered_1e7.hdf5   (12 min, 1.7 GB)
    build/bin/banyan partition inputs/sedov_3d.yml -P InitialConditions:file_name:/tmp/clustered_1e7.hdf5 \
        --ranks 2,4,8,16,32,64,128,256,512,1024 --csv tests/bench/partition_clustered.csv
"""
import argparse

import h5py
import numpy as np


def plummer_radii(rng, n, scale, truncate=10.0):
    """Radii of n points of a Plummer sphere, M(<r) = M r^3 / (r^2 + a^2)^(3/2), below truncate * a."""
    x_max = truncate**3 / (truncate**2 + 1) ** 1.5
    x = rng.uniform(0, x_max, n)
    return scale / np.sqrt(x ** (-2.0 / 3.0) - 1.0)


def directions(rng, n):
    v = rng.normal(size=(n, 3))
    return v / np.linalg.norm(v, axis=1)[:, None]


def positions(args, rng):
    n = args.n
    n_bg = int(round(args.background * n))
    parts = [rng.uniform(0, 1, (n_bg, 3))]
    n_clumped = n - n_bg
    n_clumps = args.groups * args.clumps
    # dN/dM ~ M^-2 on [1, 10]: inverse of the cumulative, M = 1 / (1 - X (1 - 1/10)).
    masses = 1.0 / (1.0 - rng.uniform(0, 1, n_clumps) * 0.9)
    counts = np.floor(masses / masses.sum() * n_clumped).astype(np.int64)
    counts[: n_clumped - counts.sum()] += 1
    group_centres = rng.uniform(0, 1, (args.groups, 3))
    offsets = directions(rng, n_clumps) * plummer_radii(rng, n_clumps, args.group_scale, 5.0)[:, None]
    centres = np.repeat(group_centres, args.clumps, axis=0) + offsets
    mean = masses.mean()
    for c in range(n_clumps):
        k = int(counts[c])
        a = args.clump_scale * (masses[c] / mean) ** (1.0 / 3.0)
        parts.append(centres[c] + directions(rng, k) * plummer_radii(rng, k, a)[:, None])
    x = np.concatenate(parts)
    return np.mod(x, 1.0)


def smoothing_lengths(x, eta, k=32):
    """eta times the mean spacing at the k-th neighbour density (periodic unit box)."""
    try:
        from scipy.spatial import cKDTree

        tree = cKDTree(x, boxsize=1.0)
        r_k = np.empty(len(x))
        chunk = 1 << 20
        for s in range(0, len(x), chunk):
            d, _ = tree.query(x[s : s + chunk], k=k + 1, workers=-1)
            r_k[s : s + chunk] = d[:, -1]
        return eta * r_k * (4 * np.pi / (3 * k)) ** (1.0 / 3.0)
    except ImportError:
        g = 128
        idx = np.minimum((x * g).astype(np.int64), g - 1)
        flat = idx[:, 0] + g * (idx[:, 1] + g * idx[:, 2])
        count = np.bincount(flat, minlength=g**3).astype(float)
        spacing = (1.0 / (count[flat] * g**3)) ** (1.0 / 3.0)
        return eta * spacing


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("-n", type=int, default=1000000, help="particles (default 1e6)")
    p.add_argument("-o", "--output", required=True, help="HDF5 file to write")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--background", type=float, default=0.3, help="fraction of particles in the uniform background")
    p.add_argument("--groups", type=int, default=24)
    p.add_argument("--clumps", type=int, default=8, help="clumps per group")
    p.add_argument("--group-scale", type=float, default=0.04)
    p.add_argument("--clump-scale", type=float, default=0.006)
    p.add_argument("--eta", type=float, default=1.2348, help="SPH:resolution_eta")
    p.add_argument("--collisionless", action="store_true",
                   help="write collisionless particles (PartType1: positions, velocities, masses, IDs)")
    args = p.parse_args()

    rng = np.random.default_rng(args.seed)
    x = positions(args, rng)
    n = len(x)
    h = None if args.collisionless else smoothing_lengths(x, args.eta)
    kind = 1 if args.collisionless else 0
    counts = np.zeros(6, dtype=np.uint64)
    counts[kind] = n
    with h5py.File(args.output, "w") as f:
        hd = f.create_group("Header")
        hd.attrs["BoxSize"] = np.array([1.0, 1.0, 1.0])
        hd.attrs["NumPart_ThisFile"] = counts
        hd.attrs["NumPart_Total"] = counts
        hd.attrs["NumPart_Total_HighWord"] = np.zeros(6, dtype=np.uint32)
        hd.attrs["MassTable"] = np.zeros(6)
        hd.attrs["Flag_Entropy_ICs"] = 0
        hd.attrs["NumFilesPerSnapshot"] = 1
        hd.attrs["Dimension"] = 3
        hd.attrs["Time"] = 0.0
        g = f.create_group(f"PartType{kind}")
        g.create_dataset("Coordinates", data=x)
        g.create_dataset("Velocities", data=np.zeros((n, 3)))
        g.create_dataset("Masses", data=np.full(n, 1.0 / n))
        g.create_dataset("ParticleIDs", data=np.arange(1, n + 1, dtype=np.uint64))
        if h is not None:
            g.create_dataset("InternalEnergy", data=np.ones(n))
            g.create_dataset("SmoothingLength", data=h)
    if h is None:
        print(f"{args.output}: {n} collisionless particles, {args.groups * args.clumps} clumps")
    else:
        print(f"{args.output}: {n} gas particles, {args.groups * args.clumps} clumps, "
              f"h from {h.min():.3g} to {h.max():.3g} (median {np.median(h):.3g})")


if __name__ == "__main__":
    main()
