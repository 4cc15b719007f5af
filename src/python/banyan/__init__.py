"""Banyan from Python: load a scene, run it step by step on the engine of ``banyan run``, read
the particles as NumPy views, start from your own arrays, checkpoint and restart.

    import banyan
    scene = banyan.Scene.load("inputs/sedov_3d.yml", overrides={"InitialConditions:n": 16})
    sim = banyan.Simulation(scene, threads=2, output="runs/sedov_py")
    sim.run(until=0.01)
    rho = sim.gas["Density"]            # a read-only view of the engine's array, no copy
    print(sim.time, sim.statistics()["e_tot"], rho.units)

Velocities and InternalEnergy may change where the engine can take a change: before the first
step (the initial conditions) and at a step end where every particle ends its step
(``run(until=t, synchronise=True)`` stops at one). There ``sim.gas["InternalEnergy"]`` is a
writable array of the values at that time (a copy: the engine's are half a kick ahead), e.g.
``u = sim.gas["InternalEnergy"]; u[hot] += e / m``; before the engine next computes anything
(a step, another field, statistics, a snapshot) what was changed is applied, and the step
begins again from it as a run begins (forces and time-steps of every particle); the array is
read-only from then on. Elsewhere these fields are read-only views like the others.
Field names are the snapshot's dataset names; the values are the engine's own: SmoothingLength
is the kernel's h (a snapshot stores the kernel support, gamma_K h), positions and smoothing
lengths of particles not active in the last step were drifted when the step needed them, and
velocities and internal energies are the leapfrog's (half a kick ahead of the step end for the
particles that start a new step). ``write_snapshot`` writes the values at ``time``. A view is
valid until the next step: the cells re-sort the particles when the space is rebuilt (use
ParticleIDs for identity).
"""

import csv
import os
import subprocess
import tempfile

import numpy as np

from . import _banyan
from ._banyan import InitialConditions, InputError, NumericalError, Scene, analytic

__version__ = _banyan.__version__
__all__ = ["Scene", "Simulation", "InitialConditions", "InputError", "NumericalError", "FieldArray", "Snapshot",
           "tradeoff", "analytic"]


class Units:
    """A field's units: exponents of mass, length, time and temperature, and the factor to cgs."""

    def __init__(self, d):
        self.mass, self.length, self.time, self.temperature = d["mass"], d["length"], d["time"], d["temperature"]
        self.to_cgs = d["to_cgs"]
        self.description = d["description"]

    def __repr__(self):
        parts = [f"{n}^{e:g}" for n, e in (("M", self.mass), ("L", self.length), ("T", self.time),
                                              ("K", self.temperature)) if e]
        return f"Units({' '.join(parts) or 'dimensionless'}; x {self.to_cgs:.6g} to cgs)"


class FieldArray(np.ndarray):
    """A NumPy array of a particle field with its ``units``."""

    def __array_finalize__(self, obj):
        self.units = getattr(obj, "units", None)


EDITABLE = ("Velocities", "InternalEnergy")


class _Edits:
    """The writable arrays handed out for the fields a user may change (EDITABLE), applied to
    the engine before it next moves or computes anything (Species, Simulation)."""

    def __init__(self, sim):
        self._sim, self.pending = sim, {}

    def editable(self):
        return not self._sim.begun or (self._sim.synchronised and not self._sim.finished)

    def apply(self):
        for (species, name), (edit, original) in list(self.pending.items()):
            edit.flags.writeable = False  # stale from now on: further writes raise
            if not np.array_equal(edit, original):
                self._sim._set_field(species, name, np.asarray(edit, dtype=float))
        self.pending.clear()


class Species:
    """One species' fields: ``species["Density"]`` is a read-only view of the engine's array
    (shape (N) or (N, 3)); Velocities and InternalEnergy are writable where a change is allowed
    (see the module's comment)."""

    def __init__(self, sim, index, edits):
        self._sim, self._index, self._edits = sim, index, edits

    def keys(self):
        return list(self._sim._fields(self._index))

    def __contains__(self, name):
        return name in self.keys()

    def _units(self, a, name):
        a = a.view(FieldArray)
        a.units = Units(self._sim._units(name))
        return a

    def __getitem__(self, name):
        if name in EDITABLE and self._edits.editable() and name in self.keys():
            key = (self._index, name)
            if key not in self._edits.pending:
                # Before the first step: the initial conditions as given; at a synchronised step
                # end: the values at that time (the engine's are half a kick ahead).
                values = (np.array(self._sim._field(self._index, name)) if not self._sim.begun
                          else np.array(self._sim._at_time(self._index, name)))
                edit = self._units(values, name)
                self._edits.pending[key] = (edit, values.copy())
            return self._edits.pending[key][0]
        self._edits.apply()
        return self._units(self._sim._field(self._index, name), name)

    def __setitem__(self, name, values):
        """Velocities or InternalEnergy of every particle, where a change is allowed (as
        writing into ``species[name]``)."""
        self._edits.apply()
        self._sim._set_field(self._index, name, np.asarray(values, dtype=float))

    def at_time(self, name):
        """A real field's values at ``sim.time``, as a copy: velocities and internal energies
        predicted from the leapfrog's mid-step values, positions drifted (what a snapshot writes)."""
        self._edits.apply()
        return self._units(self._sim._at_time(self._index, name), name)

    def __len__(self):
        return len(self._sim._field(self._index, "ParticleIDs"))


class Simulation:
    """A run of ``scene`` (a ``Scene``) on ``threads`` threads, its outputs in ``output``
    (default runs/<scene name>), from the scene's initial conditions or from ``ics`` (an
    ``InitialConditions`` of NumPy arrays)."""

    def __init__(self, scene, threads=1, output=None, ics=None, _sim=None):
        self._sim = _sim if _sim is not None else _banyan.Simulation(scene, threads, output or "", ics)
        self._edits = _Edits(self._sim)
        self.gas = Species(self._sim, 0, self._edits)
        self.collisionless = Species(self._sim, 1, self._edits)

    @classmethod
    def restart(cls, checkpoint, threads=1, overrides=None, output=None):
        """Resumes from a checkpoint folder (what ``checkpoint()`` or ``banyan run`` wrote), as
        ``banyan run --restart`` does: the same bits as the run that was not interrupted. The
        outputs go on in ``output`` (default: the folder holding the checkpoint folder)."""
        return cls(None, _sim=_banyan.Simulation.restart(os.fspath(checkpoint), threads, overrides or {},
                                                         os.fspath(output) if output else ""))

    def step(self):
        """One step; False once the run reached TimeIntegration:time_end."""
        self._edits.apply()
        return self._sim.step()

    def run(self, until=None, synchronise=False):
        """Whole steps until ``time`` >= ``until``, or to the end of the run (None); with
        ``synchronise``, on until every particle ends its step (there particles may be changed).
        Ctrl-C stops it between two steps with a checkpoint written (KeyboardInterrupt)."""
        self._edits.apply()
        self._sim.run(until, synchronise)

    time = property(lambda self: self._sim.time, doc="The time reached")
    steps = property(lambda self: self._sim.steps, doc="Steps done")
    finished = property(lambda self: self._sim.finished, doc="True at TimeIntegration:time_end")
    synchronised = property(lambda self: self._sim.synchronised,
                            doc="True when every particle ended its step at `time`")
    output = property(lambda self: self._sim.output, doc="The output folder")
    box = property(lambda self: self._sim.box, doc="The box sides (from the scene or the initial conditions)")
    periodic = property(lambda self: self._sim.periodic, doc="True in a periodic box")

    def set(self, changes):
        """Changes parameters between steps, ``{"Section:key": value}``: SPH:CFL_condition,
        Gravity:theta and Gravity:max_relative_error (the next time-steps and walks use them),
        and what a restart may change (Snapshots:*, Statistics:*, Restarts:*, a later
        TimeIntegration:time_end, ...). Any other key raises InputError naming it."""
        self._edits.apply()
        self._sim.set(changes)

    def statistics(self):
        """The conserved quantities now, as statistics.csv's columns (a dict)."""
        self._edits.apply()
        return self._sim.statistics()

    def write_snapshot(self, path):
        """A snapshot of the particles at ``time`` into ``path`` (the run's numbering untouched)."""
        self._edits.apply()
        self._sim.write_snapshot(os.fspath(path))

    def checkpoint(self, directory=None):
        """A checkpoint now, into ``directory`` (default: the run's checkpoint folder,
        Restarts:subdir of the output folder), whatever Restarts:enable says; returns the folder."""
        self._edits.apply()
        if directory is None:
            directory = os.path.join(os.fspath(self.output), self._scene_get("Restarts", "subdir"))
        self._sim.checkpoint(os.fspath(directory))
        return os.fspath(directory)

    def _scene_get(self, section, key):
        return self._sim._parameter(section, key)


def tradeoff(scene_file, vary, output=None, threads=1, reference=None, overrides=None, extra=()):
    """``banyan tradeoff`` (the same program, run as a process): ``vary`` maps Section:key to a
    list of values. Returns the rows of tradeoff.csv as a list of dicts, or a pandas DataFrame
    when pandas can be imported."""
    output = output or tempfile.mkdtemp(prefix="banyan_tradeoff_")
    args = [_banyan.executable, "tradeoff", os.fspath(scene_file), "--output", os.fspath(output),
            "--threads", str(threads)]
    for key, values in vary.items():
        args += ["--vary", f"{key}=" + ",".join(str(v) for v in values)]
    for key, value in (reference or {}).items():
        args += ["--reference", f"{key}={value}"]
    for key, value in (overrides or {}).items():
        args += ["-P", f"{key}:{value}"]
    args += list(extra)
    done = subprocess.run(args, capture_output=True, text=True)
    if done.returncode != 0:
        raise InputError(done.stderr.strip() or f"banyan tradeoff exited with {done.returncode}")
    with open(os.path.join(output, "tradeoff.csv"), newline="") as f:
        rows = list(csv.DictReader(f))
    for row in rows:
        for k, v in row.items():
            try:
                row[k] = float(v)
            except (TypeError, ValueError):
                pass
    try:
        import pandas
        return pandas.DataFrame(rows)
    except ImportError:
        return rows


from .snapshot import Snapshot  # noqa: E402  (it uses FieldArray, defined above)
