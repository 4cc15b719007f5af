#!/usr/bin/python3
"""Draws the Kelvin-Helmholtz mode amplitude M(t) of runs against the reference, as PNG.

usage: jobscripts/plot_kh.py RUN_DIR [RUN_DIR ...] [-o OUT.png] [--label TEXT ...]

Each RUN_DIR holds the snapshots of inputs/kelvin_helmholtz_2d.yml (write them often, e.g.
-P Snapshots:delta_time:0.05). M is the estimator of McNally, Lyra & Passy (2012, ApJS 201, 18,
eqs. 6-9; banyan.analytic.kh_mode): with d = exp(-4 pi |y - 1/4|) (y < 1/2; 1 - y for y in the
upper half), s = sum v_y h^2 sin(4 pi x) d, c = the same with cos, D = sum h^2 d,
M = 2 sqrt(s^2 + c^2) / D.
Two references: their Pencil Code 4096^2 curve (fig. 4, read off every 0.1 in t), and the
linearised compressible equations about the initial state, solved here (Fourier collocation in
y) from the seeded v_y = 0.01 sin(4 pi x): valid until the mode saturates (t ~ 1). The script
prints M(t) of each run and the e-folding rates fitted over 0.6 <= t <= 1.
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

# McNally et al. (2012), fig. 4: the Pencil Code reference at 4096^2, t = 0, 0.1, ..., 1.5
# (src/app/analytic/kelvin_helmholtz.h, the table banyan tradeoff judges by).
REFERENCE_T, REFERENCE_M = banyan.analytic.kh_reference()

# The initial state (McNally et al. 2012, eq. 1 and section 2): periodic unit box.
RHO1, RHO2, U1, U2, PRESSURE, GAMMA, L, K = 1.0, 2.0, 0.5, -0.5, 2.5, 5.0 / 3.0, 0.025, 4 * np.pi


def profile(y, a, b):
    """McNally's smoothed profile: a outside the stripe 1/4 < y < 3/4, b inside; and d/dy."""
    m = 0.5 * (a - b)
    f = np.select([y < 0.25, y < 0.5, y < 0.75], [a - m * np.exp((y - 0.25) / L), b + m * np.exp((0.25 - y) / L),
                                                 b + m * np.exp((y - 0.75) / L)], a - m * np.exp((0.75 - y) / L))
    df = np.select([y < 0.25, y < 0.5, y < 0.75], [-m / L * np.exp((y - 0.25) / L), -m / L * np.exp((0.25 - y) / L),
                                                  m / L * np.exp((y - 0.75) / L)], m / L * np.exp((0.75 - y) / L))
    return f, df


def interface_weight(y):
    yy = np.where(y < 0.5, y, 1 - y)
    return np.exp(-4 * np.pi * np.abs(yy - 0.25))


def linear_solution(times, n=512):
    """M(t) of the linearised Euler equations from the seed, and the largest growth rate.

    Perturbations q(y) e^{i(kx - wt)} of (v_x, v_y, P) about rho(y), U(y), uniform P obey
      w vx = k U vx - i U' vy + k P / rho,  w vy = k U vy - i P' / rho,
      w P = k U P + gamma P0 (k vx - i vy')
    (the density perturbation decouples); y is collocated on n periodic points.
    """
    y = np.arange(n) / n
    rho, _ = profile(y, RHO1, RHO2)
    u, du = profile(y, U1, U2)
    wavenumbers = 2 * np.pi * np.fft.fftfreq(n, 1.0 / n)
    deriv = np.real(np.fft.ifft(1j * wavenumbers[:, None] * np.fft.fft(np.eye(n), axis=0), axis=0))
    zero, one = np.zeros((n, n)), np.eye(n)
    a = np.block([[np.diag(K * u), np.diag(-1j * du), np.diag(K / rho)],
                  [zero, np.diag(K * u), -1j * np.diag(1 / rho) @ deriv],
                  [GAMMA * PRESSURE * K * one, -1j * GAMMA * PRESSURE * deriv, np.diag(K * u)]])
    w, v = np.linalg.eig(a)
    q0 = np.zeros(3 * n, complex)
    q0[n:2 * n] = -0.01j  # v_y = Re(-0.01 i e^{ikx}) = 0.01 sin(kx)
    coeff = np.linalg.solve(v, q0)
    d = interface_weight(y)
    m = [abs(np.sum((v @ (coeff * np.exp(-1j * w * t)))[n:2 * n] * d)) / np.sum(d) for t in times]
    return np.array(m), w.imag.max()


def mode_amplitude(snapshot):
    """(t, M) of one snapshot, McNally et al. (2012) eqs. 6-9 (banyan.analytic.kh_mode)."""
    snap = banyan.Snapshot(snapshot)
    xy = snap.gas["Coordinates"]
    return snap.time, banyan.analytic.kh_mode(xy[:, 0], xy[:, 1], snap.gas["Velocities"][:, 1],
                                             snap.gas["SmoothingLength"])


def growth_rate(t, m, t0=0.6, t1=1.0):
    sel = (t > t0 - 1e-6) & (t < t1 + 1e-6)
    return np.polyfit(t[sel], np.log(m[sel]), 1)[0] if sel.sum() >= 2 else float("nan")


def run_label(run_dir, snapshot):
    p = banyan.Snapshot(snapshot).parameters
    return "%s: n=%s, %s, eta=%s" % (os.path.basename(os.path.normpath(run_dir)), p["InitialConditions:n"],
                                      p["SPH:kernel"], p["SPH:resolution_eta"])


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("runs", nargs="+", help="run folders with snapshot_NNNN.hdf5")
    p.add_argument("-o", "--output", default="kh_mode_growth.png")
    p.add_argument("--label", nargs="*", default=[], help="legend entries, one per run")
    a = p.parse_args()

    t_lin = np.linspace(0, 1.5, 76)
    m_lin, rate_lin = linear_solution(t_lin)
    print("linear theory: fastest eigenmode grows at %.3f; M(1) = %.4f" % (rate_lin, np.interp(1.0, t_lin, m_lin)))
    print("McNally et al. (2012) reference: rate over [0.6, 1] %.3f, M(1) = %.4f"
          % (growth_rate(REFERENCE_T, REFERENCE_M), REFERENCE_M[10]))

    fig, ax = plt.subplots(figsize=(7, 4.8))
    ax.semilogy(REFERENCE_T, REFERENCE_M, "ko", label="McNally et al. (2012), Pencil 4096$^2$")
    ax.semilogy(t_lin, m_lin, "k--", lw=1, label="linear theory (rate %.2f)" % rate_lin)
    for i, run in enumerate(a.runs):
        snaps = sorted(glob.glob(os.path.join(run, "snapshot_*.hdf5")))
        if not snaps:
            raise SystemExit("%s: no snapshots" % run)
        tm = np.array([mode_amplitude(s) for s in snaps])
        t, m = tm[:, 0], tm[:, 1]
        rate = growth_rate(t, m)
        label = a.label[i] if i < len(a.label) else run_label(run, snaps[0])
        print("%s: rate over [0.6, 1] %.3f; M(t): %s" % (label, rate, " ".join("%.2f:%.4f" % tuple(x) for x in tm)))
        ax.semilogy(t, m, "-", label="%s (rate %.2f)" % (label, rate))
    ax.set_xlabel("t")
    ax.set_ylabel("mode amplitude M")
    ax.set_title("Kelvin-Helmholtz, McNally et al. (2012) set-up")
    ax.legend(fontsize=8)
    ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    fig.savefig(a.output, dpi=120)
    print("wrote", a.output)


if __name__ == "__main__":
    main()
