"""The Python module against the command line: the same engine, the same bits."""

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest

import banyan

SOURCE = Path(os.environ.get("BANYAN_SOURCE_DIR", Path(__file__).resolve().parents[2]))
SCRATCH = Path(os.environ.get("BANYAN_SCRATCH", "/tmp/banyan_python_tests"))
EXE = banyan._banyan.executable
SEDOV = str(SOURCE / "inputs" / "sedov_3d.yml")
# Sedov 16^3 to t = 0.01, two snapshots after the first; deterministic: every sum in one order.
SEDOV_KEYS = {"InitialConditions:n": 16, "TimeIntegration:time_end": 0.01, "Snapshots:delta_time": 0.005,
              "Scheduler:deterministic": True}


def scratch(name):
    d = SCRATCH / name
    shutil.rmtree(d, ignore_errors=True)
    d.mkdir(parents=True)
    return d


def cli_run(scene, keys, out, *extra):
    args = [EXE, "run", scene, "--quiet", "--threads", "1", "--output", str(out)]
    for k, v in keys.items():
        args += ["-P", f"{k}:{str(v).lower() if isinstance(v, bool) else v}"]
    done = subprocess.run(args + list(extra), capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    return done


def same_snapshots(a, b, exclude_parameters=False):
    names = sorted(p.name for p in Path(a).glob("snapshot_*.hdf5"))
    assert names, f"no snapshots in {a}"
    for n in names:
        args = ["h5diff"] + (["--exclude-path", "/Parameters"] if exclude_parameters else []) + [str(Path(a) / n),
                                                                                                  str(Path(b) / n)]
        done = subprocess.run(args, capture_output=True, text=True)
        assert done.returncode == 0, f"{n} differs: {done.stdout[:2000]}"
    return len(names)


def test_a_python_driven_run_writes_the_command_lines_snapshots_bit_for_bit():
    d = scratch("bitwise")
    cli_run(SEDOV, SEDOV_KEYS, d / "cli")
    scene = banyan.Scene.load(SEDOV, overrides=SEDOV_KEYS)
    sim = banyan.Simulation(scene, threads=1, output=str(d / "run"))
    sim.run()
    assert sim.finished and sim.time == pytest.approx(0.01, rel=1e-12)
    assert same_snapshots(d / "cli", d / "run") == 3
    # Step by step, two threads: the same bits (deterministic mode).
    sim = banyan.Simulation(banyan.Scene.load(SEDOV, overrides=SEDOV_KEYS), threads=2, output=str(d / "steps"))
    steps = 0
    while sim.step():
        steps += 1
    assert steps + 1 == sim.steps
    assert same_snapshots(d / "cli", d / "steps") == 3
    # The last step ends the run as `banyan run` does: its closing lines and last checkpoint.
    assert "done: " in (d / "steps" / "run.log").read_text()
    assert (d / "steps" / "checkpoint").is_dir()


def test_fields_are_read_only_views_of_the_engines_arrays_with_units():
    d = scratch("views")
    sim = banyan.Simulation(banyan.Scene.load(SEDOV, overrides=SEDOV_KEYS), output=str(d))
    rho = sim.gas["Density"]
    again = sim.gas["Density"]
    assert rho.shape == (16 ** 3,)
    # No copy: both views are the same memory, which the engine's next step changes in place.
    assert np.shares_memory(rho, again)
    assert rho.__array_interface__["data"][0] == again.__array_interface__["data"][0]
    x = sim.gas["Coordinates"]
    assert x.shape == (16 ** 3, 3) and not x.flags.c_contiguous  # the engine's columns, strided
    with pytest.raises(ValueError):
        rho[0] = 2.0
    assert (rho.units.mass, rho.units.length) == (1, -3)
    before = rho.copy()
    sim.run(until=0.005)
    assert not np.array_equal(rho, before)  # the blast moved on: the view shows it
    stats = sim.statistics()
    rows = np.atleast_1d(np.genfromtxt(d / "statistics.csv", delimiter=",", names=True))
    assert stats["mass"] == pytest.approx(rows["mass"][-1], rel=1e-15)
    # Energy is conserved to the scheme's accuracy (its own test bounds it at 24^3; here the
    # row at t = 0 against the state at 0.005, 10 steps in).
    assert abs(stats["e_tot"] - rows["e_tot"][0]) < 1e-2 * rows["e_tot"][0]
    with pytest.raises(KeyError, match="no field 'Dens'"):
        sim.gas["Dens"]


def test_initial_conditions_from_arrays_equal_the_same_from_an_hdf5_file():
    # A 12^3 lattice of gas in a periodic unit box, a hot centre (a small Sedov blast), given
    # as arrays and as an IC file (h5py; SmoothingLength as h: /Header Dimension marks a SWIFT
    # file, whose SmoothingLength is h): the same bits.
    d = scratch("ics")
    n = 12
    g = (np.arange(n) + 0.5) / n
    x = np.stack(np.meshgrid(g, g, g, indexing="ij"), axis=-1).reshape(-1, 3)
    N = len(x)
    m = np.full(N, 1.0 / N)
    h = np.full(N, 1.2348 / n)
    u = np.full(N, 1e-5)
    u[np.argmin(np.linalg.norm(x - 0.5, axis=1))] = 100.0
    ids = np.arange(1, N + 1, dtype=np.uint64)
    keys = {"TimeIntegration:time_end": 0.002, "Snapshots:delta_time": 0.001, "Scheduler:deterministic": True}
    ic = d / "ic.hdf5"
    with h5py.File(ic, "w") as f:
        hd = f.create_group("Header")
        hd.attrs["BoxSize"] = [1.0, 1.0, 1.0]
        hd.attrs["NumPart_ThisFile"] = np.array([N, 0, 0, 0, 0, 0], dtype=np.uint64)
        hd.attrs["NumPart_Total"] = np.array([N, 0, 0, 0, 0, 0], dtype=np.uint64)
        hd.attrs["Dimension"] = 3
        p = f.create_group("PartType0")
        for name, a in (("Coordinates", x), ("Velocities", np.zeros_like(x)), ("Masses", m),
                        ("SmoothingLength", h), ("InternalEnergy", u), ("ParticleIDs", ids)):
            p.create_dataset(name, data=a)
    cli_run(SEDOV, dict(keys, **{"InitialConditions:file_name": str(ic)}), d / "file")
    scene = banyan.Scene.load(SEDOV, overrides=keys)
    ics = banyan.InitialConditions(gas={"Coordinates": x, "Masses": m, "SmoothingLength": h, "InternalEnergy": u,
                                        "ParticleIDs": ids}, box=[1, 1, 1])
    sim = banyan.Simulation(scene, output=str(d / "arrays"), ics=ics)
    sim.run()
    # (/Parameters differ: one run names the file, the other the generator.)
    assert same_snapshots(d / "file", d / "arrays", exclude_parameters=True) == 3
    # Bad arrays: the field and the particle named.
    bad = u.copy()
    bad[7] = np.nan
    with pytest.raises(banyan.InputError, match="InternalEnergy of particle 7"):
        banyan.Simulation(scene, output=str(d / "bad"), ics=banyan.InitialConditions(
            gas={"Coordinates": x, "Masses": m, "SmoothingLength": h, "InternalEnergy": bad}, box=[1, 1, 1]))
    with pytest.raises(banyan.InputError, match="missing SmoothingLength"):
        banyan.Simulation(scene, output=str(d / "bad"), ics=banyan.InitialConditions(
            gas={"Coordinates": x, "Masses": m, "InternalEnergy": u}, box=[1, 1, 1]))


def test_scene_errors_raise_with_the_command_lines_message():
    done = subprocess.run([EXE, "check", SEDOV, "-P", "SPH:CFL_condition:-1"], capture_output=True, text=True)
    assert done.returncode == 2
    with pytest.raises(banyan.InputError) as e:
        banyan.Scene.load(SEDOV, overrides={"SPH:CFL_condition": -1})
    assert str(e.value) and str(e.value) in done.stderr
    with pytest.raises(banyan.InputError, match="Scene:nonsense"):
        banyan.Scene.load(SEDOV, overrides={"Scene:nonsense": 1})
    with pytest.raises(banyan.InputError):
        banyan.Scene.load(str(SOURCE / "inputs" / "no_such_scene.yml"))


def test_a_restart_from_python_continues_bit_for_bit():
    d = scratch("restart")
    cli_run(SEDOV, SEDOV_KEYS, d / "cli")
    sim = banyan.Simulation(banyan.Scene.load(SEDOV, overrides=SEDOV_KEYS), output=str(d / "run"))
    for _ in range(7):
        sim.step()
    folder = sim.checkpoint()
    del sim
    resumed = banyan.Simulation.restart(folder)
    assert resumed.steps == 7
    resumed.run()
    assert same_snapshots(d / "cli", d / "run") == 3


CHILD = r"""
import sys, banyan
scene = banyan.Scene.load(sys.argv[1], overrides={"InitialConditions:n": 32, "TimeIntegration:time_end": 1.0,
                                                  "Restarts:delta_hours": 100})
sim = banyan.Simulation(scene, threads=1, output=sys.argv[2])
sim.step()
print("started", flush=True)
try:
    sim.run()
except KeyboardInterrupt:
    print("interrupted at step", sim.steps, flush=True)
    sys.exit(130)
"""


def test_ctrl_c_stops_between_steps_and_leaves_a_checkpoint_that_resumes():
    d = scratch("sigint")
    child = subprocess.Popen([sys.executable, "-c", CHILD, SEDOV, str(d / "run")], stdout=subprocess.PIPE, text=True,
                             env=dict(os.environ))
    assert child.stdout.readline().strip() == "started"
    time.sleep(1.0)
    child.send_signal(signal.SIGINT)
    out, _ = child.communicate(timeout=120)
    assert child.returncode == 130, out
    step = int(out.split("interrupted at step")[1])
    assert step > 1
    # The checkpoint is of that step: the command line resumes from it.
    done = subprocess.run([EXE, "run", SEDOV, "--restart", str(d / "run" / "checkpoint"), "--quiet",
                           "-P", "TimeIntegration:time_end:1.0", "-P", "InitialConditions:n:32",
                           "-P", "Restarts:delta_hours:100", "-P", "Restarts:max_run_hours:1e-9"],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    log = (d / "run" / "run.log").read_text()
    assert f"resuming" in log and f"checkpoint written at step {step}" in log


def test_the_sedov_example_runs_and_draws_its_profile():
    d = scratch("example")
    done = subprocess.run([sys.executable, str(SOURCE / "jobscripts" / "examples" / "sedov.py"), "--n", "16",
                           "--threads", "1", "--output", str(d)], capture_output=True, text=True, timeout=300,
                          env=dict(os.environ))
    assert done.returncode == 0, done.stderr
    png = d / "sedov_profile.png"
    assert png.exists() and png.stat().st_size > 10_000
    # The blast's energy (1 in the scene) is kept to the scheme's accuracy at 16^3 (the SPH
    # tests bound the drift at 2e-3 for finer runs; 1 % here).
    energy = float(done.stdout.split("energy ")[1].split()[0])
    assert abs(energy - 1.0) < 1e-2, done.stdout


def test_tradeoff_returns_the_table_of_the_command():
    # Sod 1D, 200 particles, two Courant factors and the reference (a quarter of the scene's):
    # the rows banyan tradeoff writes, the error columns equal to those of the command run
    # alone (deterministic mode; the cost columns are wall-clock times and differ).
    d = scratch("tradeoff")
    scene = str(SOURCE / "inputs" / "sod_1d.yml")
    keys = {"InitialConditions:n": 200, "Scheduler:deterministic": "true"}
    rows = banyan.tradeoff(scene, {"SPH:CFL_condition": [0.1, 0.4]}, output=str(d / "py"), overrides=keys)
    if not isinstance(rows, list):
        rows = rows.to_dict("records")
    assert [r["SPH:CFL_condition"] for r in rows] == [0.025, 0.1, 0.4]
    done = subprocess.run([EXE, "tradeoff", scene, "-P", "InitialConditions:n:200", "-P", "Scheduler:deterministic:true",
                           "--vary", "SPH:CFL_condition=0.1,0.4", "--output", str(d / "cli")],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    import csv
    with open(d / "cli" / "tradeoff.csv", newline="") as f:
        cli = list(csv.DictReader(f))
    assert len(cli) == len(rows)
    for a, b in zip(rows, cli):
        for k in b:
            if k.startswith(("acc_err", "energy_drift", "l1_", "ref_l1")):
                assert a[k] == float(b[k]), k
    with pytest.raises(banyan.InputError, match="SPH:CFL_conditio"):
        banyan.tradeoff(scene, {"SPH:CFL_conditio": [0.1]}, output=str(d / "bad"))


def test_internal_energy_set_before_the_first_step_sets_the_first_pressures():
    # P = (gamma - 1) rho u (ideal gas): four times the internal energy of one particle gives it
    # exactly four times the pressure (a product by 4 is exact), everything else equal.
    d = scratch("set_u")
    keys = dict(SEDOV_KEYS)
    plain = banyan.Simulation(banyan.Scene.load(SEDOV, overrides=keys), output=str(d / "plain"))
    sim = banyan.Simulation(banyan.Scene.load(SEDOV, overrides=keys), output=str(d / "set"))
    ids = np.array(sim.gas["ParticleIDs"])  # the initial conditions' order (the run has not begun)
    u = np.array(sim.gas["InternalEnergy"])
    k = 5
    u[k] *= 4
    sim.gas["InternalEnergy"] = u
    assert sim.gas["InternalEnergy"][k] == u[k]
    p_set = dict(zip(sim.gas["ParticleIDs"], sim.gas["Pressure"]))  # the first forces: the run begins
    p_plain = dict(zip(plain.gas["ParticleIDs"], plain.gas["Pressure"]))
    assert p_set[ids[k]] == 4 * p_plain[ids[k]]
    assert sum(p_set[i] != p_plain[i] for i in ids) == 1
    with pytest.raises(banyan.InputError, match="before the first step, or at a step end"):
        sim.gas["InternalEnergy"] = u
    bad = u.copy()
    bad[3] = -1
    fresh = banyan.Simulation(banyan.Scene.load(SEDOV, overrides=keys), output=str(d / "bad"))
    with pytest.raises(banyan.InputError, match="InternalEnergy of particle 3"):
        fresh.gas["InternalEnergy"] = bad


def test_a_changed_output_cadence_mid_run_equals_a_restart_that_changes_it():
    # Snapshots:delta_time changed between two steps from Python, against the command line
    # resuming the checkpoint of that very step with the new value: the same snapshots, bit for
    # bit (deterministic mode).
    d = scratch("cadence")
    sim = banyan.Simulation(banyan.Scene.load(SEDOV, overrides=SEDOV_KEYS), output=str(d / "py"))
    for _ in range(7):
        sim.step()
    sim.checkpoint()
    shutil.copytree(d / "py", d / "cli")
    sim.set({"Snapshots:delta_time": 0.0025})
    sim.run()
    args = [EXE, "run", SEDOV, "--restart", str(d / "cli" / "checkpoint"), "--quiet", "--threads", "1",
            "-P", "Snapshots:delta_time:0.0025"]
    for k, v in SEDOV_KEYS.items():
        if k != "Snapshots:delta_time":
            args += ["-P", f"{k}:{str(v).lower() if isinstance(v, bool) else v}"]
    done = subprocess.run(args, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert same_snapshots(d / "py", d / "cli") == 4  # t = 0, then (step 7 is past 0.0025) 0.005, 0.0075, 0.01
    assert "changed between steps at step 7: Snapshots:delta_time" in (d / "py" / "run.log").read_text()


def test_the_courant_factor_changed_mid_run_sets_the_next_time_steps():
    # Sedov's steps are set by the Courant condition (dt = 2 gamma_K C h / v_sig; the blast's
    # particles are on the smallest bins): halving C puts every particle that starts a step
    # one bin lower, so the second half of the run takes about twice the steps (at least 1.8x:
    # the time bins are powers of two and the limiter's wake-ups are the same in both).
    d = scratch("cfl")
    counts = []
    for cfl in (None, 0.05):
        sim = banyan.Simulation(banyan.Scene.load(SEDOV, overrides=SEDOV_KEYS), output=str(d / str(cfl)))
        sim.run(until=0.005)
        at = sim.steps
        if cfl:
            sim.set({"SPH:CFL_condition": cfl})
        sim.run()
        counts.append(sim.steps - at)
    assert counts[1] >= 1.8 * counts[0], counts


def test_the_opening_angle_changed_mid_run_changes_the_next_walk():
    # Plummer, 1000 particles: the same first step; then theta 0.5 -> 0.9 for the second. The
    # accelerations differ (the change took effect) by no more than the tree's own error at
    # theta 0.9 allows (p99 ~2e-3 of |a| against direct summation, tests/bench/README.md; 2e-2
    # here for the largest of 1000).
    d = scratch("theta")
    keys = {"InitialConditions:n": 1000, "TimeIntegration:time_end": 0.5, "Scheduler:deterministic": True,
            "Restarts:enable": False}
    plummer = str(SOURCE / "inputs" / "plummer.yml")
    runs = []
    for theta in (None, 0.9):
        sim = banyan.Simulation(banyan.Scene.load(plummer, overrides=keys), output=str(d / str(theta)))
        sim.step()
        if theta:
            sim.set({"Gravity:theta": theta})
        sim.step()
        order = np.argsort(sim.collisionless["ParticleIDs"])
        runs.append(np.array(sim.collisionless["Acceleration"])[order])
    a, b = runs
    rel = np.linalg.norm(a - b, axis=1) / np.linalg.norm(a, axis=1)
    assert np.count_nonzero(rel) > 0
    assert rel.max() < 2e-2


def test_keys_that_cannot_change_mid_run_are_refused_by_name():
    d = scratch("refused")
    sim = banyan.Simulation(banyan.Scene.load(SEDOV, overrides=SEDOV_KEYS), output=str(d))
    sim.step()
    with pytest.raises(banyan.InputError, match="SPH:gamma cannot change during a run"):
        sim.set({"SPH:gamma": 1.4})
    with pytest.raises(banyan.InputError, match="CFL_condition"):
        sim.set({"SPH:CFL_condition": -1})
    with pytest.raises(banyan.InputError, match="before the end of the time-line"):
        sim.set({"TimeIntegration:time_end": 0.005})
    # A later end extends the run (a new segment of the time-line, as a restart does).
    sim.run()
    sim.set({"TimeIntegration:time_end": 0.012})
    assert not sim.finished
    sim.run()
    assert sim.finished and sim.time == pytest.approx(0.012, rel=1e-12)


def test_the_engine_runs_with_the_gil_released():
    # A Python thread counts while run() steps the engine: it gets the interpreter only if the
    # engine lets the GIL go. Its rate alone is measured first; during a run of ~0.5 s that holds
    # the GIL it would count only within one switch interval (5 ms) at the start, so a count of
    # at least a third of rate x run time shows the GIL released.
    import threading
    d = scratch("gil")
    sim = banyan.Simulation(banyan.Scene.load(SEDOV, overrides=dict(SEDOV_KEYS, **{"TimeIntegration:time_end": 0.05})),
                            output=str(d))
    sim.step()
    ticks, stop = [0], threading.Event()

    def count():
        while not stop.is_set():
            ticks[0] += 1

    worker = threading.Thread(target=count)
    worker.start()
    time.sleep(0.2)
    rate = ticks[0] / 0.2
    start = ticks[0]
    t0 = time.perf_counter()
    sim.run()
    elapsed = time.perf_counter() - t0
    counted = ticks[0] - start
    stop.set()
    worker.join()
    assert elapsed > 0.2
    assert counted > rate * elapsed / 3, (counted, rate, elapsed)


def test_a_snapshot_reads_back_what_the_engine_holds():
    # At the end of a run every particle is synchronised: the last snapshot holds the engine's
    # values, bit for bit (SmoothingLength as h: the reader divides out the support the file
    # states; the product and the quotient by gamma_K round back to h within 1 ulp).
    d = scratch("snapshot")
    sim = banyan.Simulation(banyan.Scene.load(SEDOV, overrides=SEDOV_KEYS), output=str(d))
    sim.run()
    snap = banyan.Snapshot(d / "snapshot_0002.hdf5")
    assert snap.time == sim.time and snap.box == sim.box and snap.dimension == 3
    assert snap.parameter("SPH:gamma") == pytest.approx(5 / 3, rel=1e-15)
    order_view, order_file = np.argsort(sim.gas["ParticleIDs"]), np.argsort(snap.gas["ParticleIDs"])
    assert np.array_equal(np.array(sim.gas["Density"])[order_view], snap.gas["Density"][order_file])
    h_view, h_file = np.array(sim.gas["SmoothingLength"])[order_view], snap.gas["SmoothingLength"][order_file]
    assert np.all(np.abs(h_view - h_file) <= 2.3e-16 * h_view)
    assert (snap.gas["Density"].units.mass, snap.gas["Density"].units.length) == (1, -3)
    assert len(snap.gas) == 16 ** 3 and len(snap.collisionless) == 0
    with pytest.raises(KeyError, match="PartType0/Dens"):
        snap.gas["Dens"]


def test_internal_energy_changed_at_a_synchronised_step_end_sets_the_next_pressures_and_energy():
    # At a step end where every particle ends its step, four times the internal energy of one
    # ambient particle: the step begins again from it (forces of every particle at that time),
    # so its pressure is (gamma - 1) rho u with the new u, four times its pressure before (the
    # density, from the same positions, is the same to the smoothing-length iteration's
    # tolerance: 1e-6), the total energy grows by exactly m du (to rounding), and the run goes
    # on conserving it as the scheme does (the Sedov drift over the same time, 1e-2).
    d = scratch("sync_change")
    # (dt_max 1e-3: every particle ends a step at least that often.)
    keys = dict(SEDOV_KEYS, **{"TimeIntegration:dt_max": 1e-3})
    sim = banyan.Simulation(banyan.Scene.load(SEDOV, overrides=keys), output=str(d))
    with pytest.raises(banyan.InputError, match="every particle ends its step"):
        sim.step()
        while sim.synchronised:
            sim.step()
        sim.gas["InternalEnergy"] = sim.gas.at_time("InternalEnergy")
    sim.run(until=0.004, synchronise=True)
    assert sim.synchronised and sim.time >= 0.004
    gamma = 5 / 3
    ids = np.array(sim.gas["ParticleIDs"])
    rho = np.array(sim.gas["Density"])
    u = sim.gas.at_time("InternalEnergy")
    p_before = np.array(sim.gas["Pressure"])
    k = int(np.argmin(u))  # an ambient particle, far from the blast
    assert p_before[k] == pytest.approx((gamma - 1) * rho[k] * u[k], rel=1e-12)
    e_before = sim.statistics()["e_tot"]
    m = np.array(sim.gas["Masses"])
    u_new = np.array(u)
    du = 3 * u_new[k]
    u_new[k] += du
    sim.gas["InternalEnergy"] = u_new
    assert np.array_equal(np.array(sim.gas["ParticleIDs"]), ids)
    p_after = np.array(sim.gas["Pressure"])
    assert p_after[k] == pytest.approx(4 * p_before[k], rel=1e-6)
    assert p_after[k] == pytest.approx((gamma - 1) * sim.gas["Density"][k] * u_new[k], rel=1e-12)
    e_after = sim.statistics()["e_tot"]
    assert e_after - e_before == pytest.approx(m[k] * du, rel=1e-6)
    sim.run()
    rows = np.atleast_1d(np.genfromtxt(d / "statistics.csv", delimiter=",", names=True))
    assert abs(rows["e_tot"][-1] - e_after) < 1e-2 * e_after
    assert "particles changed between steps" in (d / "run.log").read_text()


def test_internal_energy_written_in_place_between_steps_changes_the_next_pressures():
    # The same change written into the array: at a synchronised step end InternalEnergy is a
    # writable array of the values at that time; the next read of another field applies it
    # (the step begins again), so the pressure of the particle is four times what it was (the
    # density to the smoothing-length iteration's tolerance, 1e-6). The array is read-only
    # afterwards, and between steps that are not synchronised the field is a read-only view.
    d = scratch("in_place")
    keys = dict(SEDOV_KEYS, **{"TimeIntegration:dt_max": 1e-3})
    sim = banyan.Simulation(banyan.Scene.load(SEDOV, overrides=keys), output=str(d))
    sim.step()
    while sim.synchronised:
        sim.step()
    with pytest.raises(ValueError):
        sim.gas["InternalEnergy"][0] = 1.0
    sim.run(until=0.004, synchronise=True)
    p_before = np.array(sim.gas["Pressure"])
    u = sim.gas["InternalEnergy"]
    assert u.flags.writeable
    k = int(np.argmin(u))
    u_k = float(u[k])
    u[k] *= 4
    p_after = np.array(sim.gas["Pressure"])  # applied here
    assert p_after[k] == pytest.approx(4 * p_before[k], rel=1e-6)
    assert sim.gas.at_time("InternalEnergy")[k] == pytest.approx(4 * u_k, rel=1e-12)
    with pytest.raises(ValueError):
        u[k] = 0.0
    # Read without a change: nothing is computed again (the run stays the same bits).
    plain = banyan.Simulation(banyan.Scene.load(SEDOV, overrides=SEDOV_KEYS), output=str(d / "read"))
    plain.run(until=0.005, synchronise=True)
    np.array(plain.gas["InternalEnergy"])
    plain.run()
    cli_run(SEDOV, SEDOV_KEYS, d / "cli")
    assert same_snapshots(d / "cli", d / "read") == 3
    assert "particles changed" not in (d / "read" / "run.log").read_text()


def test_a_checkpoint_anywhere_resumes_into_another_folder_and_snapshots_on_demand():
    # checkpoint(dir) writes even with Restarts:enable false; restart(dir, output=...) goes on
    # there: its snapshots are the uninterrupted run's (deterministic mode). write_snapshot at
    # the end holds the particles of the run's last snapshot (every particle synchronised).
    d = scratch("checkpoint_dir")
    keys = dict(SEDOV_KEYS, **{"Restarts:enable": False})
    cli_run(SEDOV, keys, d / "cli")
    sim = banyan.Simulation(banyan.Scene.load(SEDOV, overrides=keys), output=str(d / "first"))
    for _ in range(12):  # past t = 0.005: the second half's snapshot is written after the restart
        sim.step()
    assert sim.time > 0.005
    assert sim.checkpoint(d / "elsewhere") == str(d / "elsewhere")
    assert not (d / "first" / "checkpoint").exists()
    resumed = banyan.Simulation.restart(d / "elsewhere", output=d / "second")
    resumed.run()
    names = sorted(p.name for p in (d / "second").glob("snapshot_*.hdf5"))
    assert names == ["snapshot_0002.hdf5"]
    done = subprocess.run(["h5diff", str(d / "cli" / names[0]), str(d / "second" / names[0])], capture_output=True,
                          text=True)
    assert done.returncode == 0, done.stdout[:2000]
    resumed.write_snapshot(d / "now.hdf5")
    for group in ("/PartType0/Coordinates", "/PartType0/Density", "/PartType0/Velocities", "/PartType0/InternalEnergy"):
        done = subprocess.run(["h5diff", str(d / "cli" / names[0]), str(d / "now.hdf5"), group, group],
                              capture_output=True, text=True)
        assert done.returncode == 0, group + ": " + done.stdout[:2000]


def test_initial_conditions_may_set_the_boundary_and_the_scene_still_refuses_what_it_refuses():
    n = 8
    g = (np.arange(n) + 0.5) / n
    x = np.stack(np.meshgrid(g, g, g, indexing="ij"), axis=-1).reshape(-1, 3)
    gas = {"Coordinates": x, "Masses": np.full(len(x), 1.0 / len(x)), "SmoothingLength": np.full(len(x), 1.2348 / n),
           "InternalEnergy": np.full(len(x), 1.0)}
    d = scratch("boundary")
    scene = banyan.Scene.load(SEDOV, overrides=SEDOV_KEYS)
    assert scene.periodic
    sim = banyan.Simulation(scene, output=str(d / "open"),
                            ics=banyan.InitialConditions(gas=gas, box=[1, 1, 1], periodic=False))
    assert not sim.periodic
    # Self-gravity in a periodic box is TreePM, whose mesh is a cube: another box is refused.
    evrard = banyan.Scene.load(str(SOURCE / "inputs" / "evrard.yml"))
    with pytest.raises(banyan.InputError, match="needs a cube"):
        banyan.Simulation(evrard, output=str(d / "evrard"),
                          ics=banyan.InitialConditions(gas=gas, box=[1, 1, 2], periodic=True))


def test_the_sedov_set_up_done_from_python_runs_as_the_generators_bit_for_bit():
    # The scene's cold lattice without the blast (InitialConditions:energy 0), the energy put in
    # from Python before the first step: the same snapshots as the generator's blast.
    d = scratch("sedov_setup")
    cli_run(SEDOV, SEDOV_KEYS, d / "cli")
    sim = banyan.Simulation(banyan.Scene.load(SEDOV, overrides=dict(SEDOV_KEYS, **{"InitialConditions:energy": 0})),
                            output=str(d / "py"))
    sys.path.insert(0, str(SOURCE / "jobscripts" / "examples"))
    from sedov import put_blast  # the example's set-up (as src/ics/sedov.cpp, the same bits)
    put_blast(sim, 16)
    sim.run()
    # (/Parameters differ in InitialConditions:energy.)
    assert same_snapshots(d / "cli", d / "py", exclude_parameters=True) == 3


def test_the_kelvin_helmholtz_mode_of_a_seeded_lattice_is_its_amplitude():
    # v_y = A sin(4 pi x + phase) on a lattice: M = A exactly (the sums of sin(kx + phase) sin(kx)
    # and ... cos(kx) over equally spaced x are N/2 cos(phase), N/2 sin(phase)); the reference
    # curve is the one banyan tradeoff judges by (McNally et al. 2012, M(0) = 0.01).
    x, y = np.meshgrid((np.arange(32) + 0.5) / 32, (np.arange(32) + 0.5) / 32)
    x, y = x.ravel(), y.ravel()
    vy = 0.01 * np.sin(4 * np.pi * x + 0.3)
    assert abs(banyan.analytic.kh_mode(x, y, vy, np.full(x.size, 0.05)) - 0.01) < 1e-14
    t, m = banyan.analytic.kh_reference()
    assert len(t) == len(m) == 16 and t[0] == 0 and abs(t[-1] - 1.5) < 1e-12 and abs(m[0] - 0.01) < 1e-15
