#!/usr/bin/pvpython
"""Opens Banyan's XDMF files with each of ParaView's XDMF readers (XDMFReader, Xdmf3ReaderS,
Xdmf3ReaderT) and checks what ParaView shows: at every time step, N points and N vertex cells
(N = the particles of the snapshot of that time), ParticleIDs, positions and velocities equal
to that file's exactly, the reader's time steps equal to the snapshots' /Header Time.

Not run by ctest (ParaView takes 0.8 GB and 2 minutes to install): run it by hand, e.g.
  xvfb-run -a pvpython tests/io/check_paraview.py [--big-ids] RUN/snapshot_0000.xmf RUN/snapshots.xmf
--big-ids also checks a copy of each single-snapshot file (in a temporary folder) whose
ParticleIDs are moved above 2^33 (up to 2^62 + N). Prints one line per reader, file and time,
then "check_paraview: OK" and exits 0 when all pass.
"""
import os
import shutil
import sys
import tempfile
import xml.etree.ElementTree as ET

import h5py
import numpy as np
from paraview import servermanager as sm
from paraview.simple import Delete, XDMFReader
from vtkmodules.util.numpy_support import vtk_to_numpy

READERS = ("XDMFReader", "Xdmf3ReaderS", "Xdmf3ReaderT")
VTK_VERTEX, VTK_POLY_VERTEX = 1, 2
failures = []


def check(condition, what):
    if not condition:
        failures.append(what)
        print("  FAILED:", what)


def snapshots_of(xmf):
    """[(time, hdf5 path)] of the snapshots an .xmf file holds, in its order."""
    top = ET.parse(xmf).getroot().find("Domain").find("Grid")
    collections = top.findall("Grid") if top.get("CollectionType") == "Temporal" else [top]
    out = []
    for c in collections:
        item = c.find("Grid").find("Geometry").find("DataItem")
        name = item.text.strip().split(":")[0]
        out.append((float(c.find("Time").get("Value")), os.path.join(os.path.dirname(xmf), name)))
    return out


def open_reader(name, xmf):
    if name == "XDMFReader":
        return XDMFReader(FileNames=[xmf])
    return getattr(sm.sources, name)(FileName=xmf)


def leaves(data):
    """The non-empty datasets of a composite dataset, in order."""
    out = []
    it = data.NewIterator()
    it.InitTraversal()
    while not it.IsDoneWithTraversal():
        block = it.GetCurrentDataObject()
        if block is not None and block.GetNumberOfPoints() > 0:
            out.append(block)
        it.GoToNextItem()
    return out


def check_step(name, reader, xmf, time, hdf5):
    with h5py.File(hdf5, "r") as f:
        header_time = float(f["Header"].attrs["Time"])
        groups = [g for g in sorted(f) if g.startswith("PartType") and "Coordinates" in f[g]]
        ids = [f[g]["ParticleIDs"][:].astype(np.int64) for g in groups]
        positions = [f[g]["Coordinates"][:] for g in groups]
        velocities = [f[g]["Velocities"][:] for g in groups]
    n = sum(len(i) for i in ids)
    data = sm.Fetch(reader)
    blocks = leaves(data)
    points, cells = data.GetNumberOfPoints(), data.GetNumberOfCells()
    vertex_cells = sum(
        1 for b in blocks for c in range(b.GetNumberOfCells())
        if b.GetCellType(c) in (VTK_VERTEX, VTK_POLY_VERTEX) and b.GetCell(c).GetNumberOfPoints() == 1)
    ids_exact = len(blocks) == len(ids) and all(
        b.GetPointData().GetArray("ParticleIDs") is not None
        and np.array_equal(vtk_to_numpy(b.GetPointData().GetArray("ParticleIDs")).astype(np.int64), i)
        for b, i in zip(blocks, ids))
    # The data of this time step's file: positions and velocities as stored.
    same_values = len(blocks) == len(ids) and all(
        np.array_equal(vtk_to_numpy(b.GetPoints().GetData()), x)
        and np.array_equal(vtk_to_numpy(b.GetPointData().GetArray("Velocities")), v)
        for b, x, v in zip(blocks, positions, velocities))
    print(f"{name:13s} {os.path.basename(xmf):22s} t={time:<10g} points {points:7d} cells {cells:7d} "
          f"(vertex cells {vertex_cells}) of N={n}; IDs exact: {ids_exact} (max {max(int(i.max()) for i in ids)}); "
          f"positions, velocities exact: {same_values}")
    check(points == n and cells == n and vertex_cells == n, f"{name} {xmf} t={time}: counts")
    check(ids_exact, f"{name} {xmf} t={time}: ParticleIDs")
    check(same_values, f"{name} {xmf} t={time}: positions or velocities differ from {hdf5}'s")
    check(time == header_time, f"{xmf}: time {time} != /Header Time {header_time} of {hdf5}")


def check_file(xmf):
    expected = snapshots_of(xmf)
    for name in READERS:
        reader = open_reader(name, xmf)
        reader.UpdatePipelineInformation()
        values = reader.TimestepValues  # a bare float for a single time step
        steps = [float(values)] if isinstance(values, (int, float)) else [float(t) for t in values]
        print(f"{name:13s} {os.path.basename(xmf):22s} time steps {steps}")
        check(steps == [t for t, _ in expected], f"{name} {xmf}: time steps {steps}, expected {[t for t, _ in expected]}")
        for time, hdf5 in expected:
            reader.UpdatePipeline(time)
            check_step(name, reader, xmf, time, hdf5)
        Delete(reader)


def big_id_copy(xmf, folder):
    """A copy of a single-snapshot .xmf and its file, with ParticleIDs 2^33 + k and 2^62 + k."""
    (_, hdf5), = snapshots_of(xmf)
    name = os.path.basename(hdf5)
    copy = os.path.join(folder, "bigids_" + name)
    shutil.copyfile(hdf5, copy)
    with h5py.File(copy, "r+") as f:
        for g in [g for g in f if g.startswith("PartType") and "ParticleIDs" in f[g]]:
            ids = f[g]["ParticleIDs"]
            base = np.uint64(2**62 if g == "PartType1" else 2**33 + 5)
            ids[...] = ids[:].astype(np.uint64) + base
    text = open(xmf).read().replace(name + ":", "bigids_" + name + ":")
    out = os.path.join(folder, "bigids_" + os.path.basename(xmf))
    with open(out, "w") as f:
        f.write(text)
    return out


def main(args):
    big = "--big-ids" in args
    files = [a for a in args if a != "--big-ids"]
    folder = tempfile.mkdtemp(prefix="check_paraview_")
    try:
        for xmf in files:
            check_file(xmf)
            if big and len(snapshots_of(xmf)) == 1:
                check_file(big_id_copy(xmf, folder))
    finally:
        shutil.rmtree(folder)
    if failures:
        print(f"check_paraview: FAILED ({len(failures)} checks)")
        sys.exit(1)
    print("check_paraview: OK")


if __name__ == "__main__":
    main(sys.argv[1:])
