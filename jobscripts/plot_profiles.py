#!/usr/bin/python3
"""Draws a hydrodynamics problem's profile against its analytic solution, as PNG.

usage: jobscripts/plot_profiles.py PROBLEM SNAPSHOT [-o OUT.png]
PROBLEM: sod (1D or 3D tube), sedov, noh, gresho.
Exact solutions: Sod by the exact Riemann solver (Toro 2009, ch. 4); Sedov-Taylor in the
parametric form of Landau & Lifshitz (section 106); Noh (1987); Gresho & Chan (1990).
"""
import argparse
import math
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


def riemann(left, right, gamma, s):
    """Exact Riemann solution (rho, u, p) at x/t = s (array), Toro ch. 4."""
    (rl, ul, pl), (rr, ur, pr) = left, right
    g = gamma
    cl, cr = math.sqrt(g * pl / rl), math.sqrt(g * pr / rr)

    def f(p, rk, pk, ck):
        if p > pk:
            a, b = 2 / ((g + 1) * rk), (g - 1) / (g + 1) * pk
            return (p - pk) * math.sqrt(a / (p + b))
        return 2 * ck / (g - 1) * ((p / pk) ** ((g - 1) / (2 * g)) - 1)

    lo, hi = 1e-12, 10 * max(pl, pr)
    for _ in range(200):  # bisection on Toro's eq. (4.5)
        mid = 0.5 * (lo + hi)
        if f(mid, rl, pl, cl) + f(mid, rr, pr, cr) + ur - ul > 0:
            hi = mid
        else:
            lo = mid
    ps = 0.5 * (lo + hi)
    us = 0.5 * (ul + ur) + 0.5 * (f(ps, rr, pr, cr) - f(ps, rl, pl, cl))
    out = np.zeros((len(s), 3))
    for k, x in enumerate(s):
        if x <= us:
            if ps > pl:
                sl = ul - cl * math.sqrt((g + 1) / (2 * g) * ps / pl + (g - 1) / (2 * g))
                r = ps / pl
                out[k] = (rl, ul, pl) if x <= sl else (rl * (r + (g - 1) / (g + 1)) / ((g - 1) / (g + 1) * r + 1), us, ps)
            else:
                cs = cl * (ps / pl) ** ((g - 1) / (2 * g))
                if x <= ul - cl:
                    out[k] = (rl, ul, pl)
                elif x >= us - cs:
                    out[k] = (rl * (ps / pl) ** (1 / g), us, ps)
                else:
                    c = 2 / (g + 1) + (g - 1) / ((g + 1) * cl) * (ul - x)
                    out[k] = (rl * c ** (2 / (g - 1)), 2 / (g + 1) * (cl + (g - 1) / 2 * ul + x), pl * c ** (2 * g / (g - 1)))
        else:
            if ps > pr:
                sr = ur + cr * math.sqrt((g + 1) / (2 * g) * ps / pr + (g - 1) / (2 * g))
                r = ps / pr
                out[k] = (rr, ur, pr) if x >= sr else (rr * (r + (g - 1) / (g + 1)) / ((g - 1) / (g + 1) * r + 1), us, ps)
            else:
                cs = cr * (ps / pr) ** ((g - 1) / (2 * g))
                if x >= ur + cr:
                    out[k] = (rr, ur, pr)
                elif x <= us + cs:
                    out[k] = (rr * (ps / pr) ** (1 / g), us, ps)
                else:
                    c = 2 / (g + 1) - (g - 1) / ((g + 1) * cr) * (ur - x)
                    out[k] = (rr * c ** (2 / (g - 1)), 2 / (g + 1) * (-cr + (g - 1) / 2 * ur + x), pr * c ** (2 * g / (g - 1)))
    return out


def sedov(gamma):
    """(x, rho/rho0, xi0) of the Sedov-Taylor solution, Landau & Lifshitz eqs. 106.6-106.9."""
    g = gamma
    n1 = -(13 * g * g - 7 * g + 12) / ((3 * g - 1) * (2 * g + 1))
    n2, n3 = 5 * (g - 1) / (2 * g + 1), 3 / (2 * g + 1)
    n4, n5 = -n1 / (2 - g), -2 / (2 - g)
    V = 1 / g + (2 / (g + 1) - 1 / g) * np.linspace(0, 1, 200001)[1:] ** 2
    x = (((g + 1) / 2 * V) ** -2 * ((g + 1) / (7 - g) * (5 - (3 * g - 1) * V)) ** n1
         * ((g + 1) / (g - 1) * (g * V - 1)) ** n2) ** 0.2
    G = ((g + 1) / (g - 1) * ((g + 1) / (g - 1) * (g * V - 1)) ** n3
         * ((g + 1) / (7 - g) * (5 - (3 * g - 1) * V)) ** n4 * ((g + 1) / (g - 1) * (1 - V)) ** n5)
    Z = g * (g - 1) * (1 - V) * V * V / (2 * (g * V - 1))
    I = np.trapz(G * x ** 4 * (0.5 * V * V + Z / (g * (g - 1))), x)
    return x, G, (25 / (16 * math.pi * I)) ** 0.2


def load(path):
    snap = banyan.Snapshot(path)
    d = {k: snap.gas[k] for k in ("Coordinates", "Velocities", "Density", "Pressure") if k in snap.gas}
    d["time"] = snap.time
    d["box"] = np.array(snap.box)
    d["gamma"] = snap.parameter("SPH:gamma")
    return d


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("problem", choices=["sod", "sedov", "noh", "gresho"])
    p.add_argument("snapshot")
    p.add_argument("-o", "--output")
    a = p.parse_args()
    d = load(a.snapshot)
    t, x, v = d["time"], d["Coordinates"], d["Velocities"]
    out = a.output or a.snapshot.rsplit(".", 1)[0] + f"_{a.problem}.png"
    if a.problem == "sod":
        fig, axs = plt.subplots(1, 3, figsize=(13, 3.8))
        xs = np.linspace(0.5, 1.5, 800)
        ex = riemann((1.0, 0.0, 1.0), (0.125, 0.0, 0.1), d["gamma"], (xs - 1.0) / t)
        for ax, q, k, name in zip(axs, (d["Density"], v[:, 0], d["Pressure"]), range(3), ("density", "velocity", "pressure")):
            sel = (x[:, 0] > 0.5) & (x[:, 0] < 1.5)
            ax.plot(x[sel, 0], q[sel], ".", ms=1.5, alpha=0.5, label="Banyan")
            ax.plot(xs, ex[:, k], "k-", lw=1, label="exact")
            ax.set_xlabel("x")
            ax.set_ylabel(name)
        axs[0].legend()
    else:
        c = 0.5 * d["box"]
        r = np.linalg.norm((x - c)[:, : (2 if a.problem == "gresho" else 3)], axis=1)
        fig, ax = plt.subplots(figsize=(6, 4.2))
        if a.problem == "sedov":
            xx, G, xi0 = sedov(d["gamma"])
            R = xi0 * t ** 0.4  # E = rho = 1
            ax.plot(r, d["Density"], ".", ms=1, alpha=0.3, label="Banyan")
            ax.plot(np.concatenate([xx * R, [R, 1.5 * R]]), np.concatenate([G, [1, 1]]), "k-", label="Sedov-Taylor")
            ax.set_xlim(0, 1.5 * R)
            ax.set_ylabel("density")
        elif a.problem == "noh":
            rs = np.linspace(1e-3, 0.6, 600)
            ax.plot(r, d["Density"], ".", ms=1, alpha=0.3, label="Banyan")
            ax.plot(rs, np.where(rs < t / 3, 64.0, (1 + t / rs) ** 2), "k-", label="Noh (1987)")
            ax.set_xlim(0, 0.6)
            ax.set_ylabel("density")
        else:
            vphi = (-(x[:, 1] - c[1]) * v[:, 0] + (x[:, 0] - c[0]) * v[:, 1]) / np.maximum(r, 1e-300)
            rs = np.linspace(0, 0.5, 500)
            ax.plot(r, vphi, ".", ms=1, alpha=0.3, label="Banyan")
            ax.plot(rs, np.where(rs < 0.2, 5 * rs, np.where(rs < 0.4, 2 - 5 * rs, 0)), "k-", label="Gresho & Chan (1990)")
            ax.set_xlim(0, 0.5)
            ax.set_ylabel("v_phi")
        ax.set_xlabel("r")
        ax.legend()
    fig.suptitle(f"{a.problem}  t = {t:.4g}")
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    print(f"wrote {out}")


if __name__ == "__main__":
    sys.exit(main())
