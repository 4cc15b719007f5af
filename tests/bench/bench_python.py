#!/usr/bin/python3
"""The Python module's overhead: Sedov 3D 32^3 to t = 0.05 run by `banyan run` and by
`banyan.Simulation.run()` (and step by step), alternately, the same threads; and the cost of a
field view against the particle count (it should not grow: no copy).

    PYTHONPATH=build/python tests/bench/bench_python.py [--repeat 3] [--threads 2]
"""

import argparse
import os
import subprocess
import tempfile
import time

import numpy as np

import banyan

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
SCENE = os.path.join(ROOT, "inputs", "sedov_3d.yml")


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--n", type=int, default=32)
    a = p.parse_args()
    keys = {"InitialConditions:n": a.n, "TimeIntegration:time_end": 0.05, "Restarts:enable": False}
    with open("/proc/cpuinfo") as f:
        flags = f.read()
    print("cpu:", "AVX-512" if "avx512f" in flags else "AVX2" if "avx2" in flags else "other")
    out = tempfile.mkdtemp(prefix="bench_python_")
    times = {"cli": [], "python run()": [], "python step()": []}
    for r in range(a.repeat):
        t0 = time.perf_counter()
        args = [banyan._banyan.executable, "run", SCENE, "--quiet", "--threads", str(a.threads), "--output",
                os.path.join(out, f"cli{r}")]
        for k, v in keys.items():
            args += ["-P", f"{k}:{str(v).lower() if isinstance(v, bool) else v}"]
        subprocess.run(args, check=True, capture_output=True)
        times["cli"].append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        sim = banyan.Simulation(banyan.Scene.load(SCENE, overrides=keys), threads=a.threads,
                                output=os.path.join(out, f"py{r}"))
        sim.run()
        times["python run()"].append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        sim = banyan.Simulation(banyan.Scene.load(SCENE, overrides=keys), threads=a.threads,
                                output=os.path.join(out, f"st{r}"))
        while sim.step():
            pass
        times["python step()"].append(time.perf_counter() - t0)
    base = min(times["cli"])
    for k, v in times.items():
        print(f"{k:14s} min {min(v):7.3f} s  median {np.median(v):7.3f} s  ratio (min) {min(v) / base:.3f}")
    # A view's cost at two particle counts.
    for n in (16, 48):
        sim = banyan.Simulation(banyan.Scene.load(SCENE, overrides={"InitialConditions:n": n,
                                                                    "Restarts:enable": False}),
                                output=os.path.join(out, f"v{n}"))
        sim.gas["Density"]  # the first forces
        t0 = time.perf_counter()
        for _ in range(2000):
            sim.gas["Density"]
        print(f"view of Density, {n ** 3:7d} particles: {(time.perf_counter() - t0) / 2000 * 1e6:.2f} us")


if __name__ == "__main__":
    main()
