#!/usr/bin/python3
"""Checks the structure of Banyan's XDMF files against what ParaView's readers need (the CI
stand-in for tests/io/check_paraview.py, which runs the readers themselves):

- the XML parses; the root is Xdmf with one Domain;
- every Uniform grid has a Polyvertex topology of N elements, one node each, whose explicit
  connectivity DataItem holds 0, 1, ..., N-1 (ParaView's Xdmf3 readers build no cells
  without it), N being the rows of the grid's Coordinates;
- every DataItem names an existing HDF5 dataset whose shape equals its Dimensions and whose
  element type its NumberType and Precision describe; 64-bit integers are declared Int
  Precision="8" (the readers take UInt Precision="8" for 32-bit);
- the top-level grid is a temporal collection (a sidecar holds one snapshot; without it the
  Xdmf3 readers report no time) whose times are its snapshots' /Header Time, increasing.

Usage: check_xdmf.py FILE.xmf [FILE.xmf ...] [--series N]: with --series, the first file
must be a time series of N snapshots. Prints "check_xdmf: OK" and exits 0 when all pass.
"""
import os
import sys
import xml.etree.ElementTree as ET

import h5py
import numpy as np


def fail(what):
    print("check_xdmf: FAILED:", what)
    sys.exit(1)


def check(condition, what):
    if not condition:
        fail(what)


def open_item(item, folder, files):
    """(h5py dataset, declared dimensions) of a DataItem."""
    check(item.get("Format") == "HDF", f"DataItem {item.text} is not Format=HDF")
    name, _, path = item.text.strip().partition(":")
    full = os.path.join(folder, name)
    if full not in files:
        check(os.path.exists(full), f"{name} (referenced by a DataItem) does not exist")
        files[full] = h5py.File(full, "r")
    f = files[full]
    check(path in f, f"{name} has no dataset {path}")
    ds = f[path]
    dims = tuple(int(d) for d in item.get("Dimensions").split())
    check(ds.shape == dims, f"{name}:{path} has shape {ds.shape}, the DataItem says {dims}")
    number, precision = item.get("NumberType", "Float"), int(item.get("Precision", "4"))
    kind = ds.dtype.kind
    expected = {"f": "Float", "i": "Int", "u": "UInt"}.get(kind)
    if kind in "iu" and ds.dtype.itemsize == 1:
        expected = "Char" if kind == "i" else "UChar"
    if kind == "u" and ds.dtype.itemsize == 8:
        expected = "Int"  # UInt Precision="8" is read as 32-bit by ParaView's readers
    check(number == expected, f"{name}:{path} ({ds.dtype}) declared NumberType={number}, expected {expected}")
    check(precision == ds.dtype.itemsize, f"{name}:{path} ({ds.dtype}) declared Precision={precision}")
    return f, ds


def check_uniform(grid, folder, files):
    """Checks one species grid; returns (its file, N)."""
    name = grid.get("Name")
    geometry = grid.find("Geometry")
    check(geometry is not None, f"grid {name} has no Geometry")
    f, coords = open_item(geometry.find("DataItem"), folder, files)
    n = coords.shape[0]
    topology = grid.find("Topology")
    check(topology is not None, f"grid {name} has no Topology")
    check(topology.get("TopologyType") == "Polyvertex", f"grid {name}: TopologyType {topology.get('TopologyType')}")
    check(int(topology.get("NumberOfElements")) == n, f"grid {name}: NumberOfElements != {n} particles")
    check(topology.get("NodesPerElement") == "1", f"grid {name}: NodesPerElement is not 1")
    item = topology.find("DataItem")
    check(item is not None, f"grid {name}: the topology has no explicit connectivity")
    _, vertices = open_item(item, folder, files)
    check(np.array_equal(vertices[:], np.arange(n)), f"grid {name}: the connectivity is not 0..{n - 1}")
    for attribute in grid.findall("Attribute"):
        _, ds = open_item(attribute.find("DataItem"), folder, files)
        check(ds.shape[0] == n, f"grid {name}: attribute {attribute.get('Name')} has {ds.shape[0]} rows")
        if ds.dtype.kind in "iu" and ds.dtype.itemsize == 8:
            check(attribute.find("DataItem").get("NumberType") == "Int", f"{attribute.get('Name')}: not Int 8")
    return f, n


def check_snapshot(collection, folder, files):
    """Checks a snapshot's spatial collection; returns (time, file)."""
    check(collection.get("GridType") == "Collection" and collection.get("CollectionType") == "Spatial",
          f"{collection.get('Name')} is not a spatial collection")
    time = collection.find("Time")
    check(time is not None, f"{collection.get('Name')} has no Time")
    grids = collection.findall("Grid")
    check(grids, f"{collection.get('Name')} has no grids")
    owner = None
    for grid in grids:
        f, n = check_uniform(grid, folder, files)
        owner = owner or f
        check(f == owner, f"{collection.get('Name')} mixes files")
        check(int(f["Header"].attrs["NumPart_ThisFile"][int(grid.get("Name")[8:])]) == n,
              f"{grid.get('Name')}: NumPart_ThisFile differs from the rows of Coordinates")
    t = float(time.get("Value"))
    check(t == float(owner["Header"].attrs["Time"]), f"{collection.get('Name')}: Time {t} != /Header Time")
    return t, owner


def main(args):
    series = None
    if "--series" in args:
        i = args.index("--series")
        series = int(args[i + 1])
        del args[i:i + 2]
    for k, path in enumerate(args):
        files = {}
        domain = ET.parse(path).getroot()
        check(domain.tag == "Xdmf", f"{path}: root {domain.tag}")
        top = domain.find("Domain").findall("Grid")
        check(len(top) == 1, f"{path}: {len(top)} top-level grids")
        folder = os.path.dirname(path)
        if top[0].get("CollectionType") == "Temporal":
            times = [check_snapshot(c, folder, files)[0] for c in top[0].findall("Grid")]
            check(all(a < b for a, b in zip(times, times[1:])), f"{path}: times {times} do not increase")
            if series is not None and k == 0:
                check(len(times) == series, f"{path}: {len(times)} snapshots, expected {series}")
            print(f"check_xdmf: {path}: {len(times)} snapshots, times {times}")
        else:
            fail(f"{path}: the top-level grid is not a temporal collection (the Xdmf3 readers report no time)")
        for f in files.values():
            f.close()
    print("check_xdmf: OK")


if __name__ == "__main__":
    main(sys.argv[1:])
