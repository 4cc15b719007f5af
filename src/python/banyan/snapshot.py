"""Snapshots read back: the header, the parameters and each species' fields with their units,
for the analysis scripts (jobscripts/) and notebooks. Banyan's own files, and SWIFT/GADGET
files as far as they carry the same names.

    snap = banyan.Snapshot("runs/sedov/snapshot_0002.hdf5")
    snap.time, snap.box, snap.dimension, snap.parameters["SPH:gamma"], snap.units["UnitLength_in_cm"]
    rho = snap.gas["Density"]          # a FieldArray with .units (from the dataset's attributes)

SmoothingLength is given as the kernel's h, as ``Simulation.gas`` gives it: a Banyan snapshot
stores the kernel support gamma_K h (/Code "SmoothingLength convention"), which is divided out.
"""

import h5py
import numpy as np

from . import FieldArray, Units  # (defined before the package imports this module)


def _text(v):
    return v.decode() if isinstance(v, bytes) else v


class SnapshotUnits(Units):
    """A field's units as the snapshot states them (SWIFT's attribute names)."""

    def __init__(self, attrs):
        e = {k: float(attrs.get(f"{k} exponent", 0.0)) for k in ("U_M", "U_L", "U_t", "U_T")}
        super().__init__({"mass": e["U_M"], "length": e["U_L"], "time": e["U_t"], "temperature": e["U_T"],
                          "to_cgs": float(attrs.get("Conversion factor to CGS (not including cosmology)", 1.0)),
                          "description": _text(attrs.get("Description", ""))})


class SnapshotSpecies:
    """One particle type of a snapshot: ``species["Density"]`` reads the dataset."""

    def __init__(self, snapshot, group):
        self._snapshot, self._group = snapshot, group

    def keys(self):
        with h5py.File(self._snapshot.path, "r") as f:
            return list(f[self._group].keys()) if self._group in f else []

    def __contains__(self, name):
        return name in self.keys()

    def __len__(self):
        return int(self._snapshot.counts[int(self._group[-1])])

    def __getitem__(self, name):
        with h5py.File(self._snapshot.path, "r") as f:
            if self._group not in f or name not in f[self._group]:
                raise KeyError(f"{self._snapshot.path}: no dataset /{self._group}/{name}")
            ds = f[self._group][name]
            a = ds[...].view(FieldArray)
            a.units = SnapshotUnits(ds.attrs)
        if name == "SmoothingLength" and self._snapshot.support_over_h != 1.0:
            a = a / self._snapshot.support_over_h  # (the units, a length, stay)
        return a


class Snapshot:
    """A snapshot file (see the module's comment)."""

    def __init__(self, path):
        self.path = str(path)
        with h5py.File(self.path, "r") as f:
            if "Header" not in f:
                raise ValueError(f"{self.path}: no /Header (not a snapshot)")
            h = f["Header"].attrs
            self.time = float(h["Time"])
            self.dimension = int(h.get("Dimension", 3))
            box = np.array(h["BoxSize"], dtype=float).ravel()
            self.box = tuple(np.repeat(box, 3) if box.size == 1 else box)
            self.counts = [int(n) for n in h["NumPart_Total"]]
            self.step = int(h["Step"]) if "Step" in h else None
            self.parameters = ({k: _text(v) for k, v in f["Parameters"].attrs.items()} if "Parameters" in f else {})
            # /Units: the unit system (UnitLength_in_cm, UnitMass_in_g, UnitTime_in_s, ...).
            self.units = ({k: float(np.ravel(v)[0]) for k, v in f["Units"].attrs.items()} if "Units" in f else {})
            code = f["Code"].attrs if "Code" in f else {}
            convention = _text(code.get("SmoothingLength convention", "h"))
            self.support_over_h = float(code["Kernel support over h"]) if convention == "support radius" else 1.0
        self.gas = SnapshotSpecies(self, "PartType0")
        self.collisionless = SnapshotSpecies(self, "PartType1")

    def parameter(self, key, kind=float):
        """A parameter of the run ("Section:key") as `kind`."""
        return kind(self.parameters[key])
