"""task_profile.py: a run's run.log and task dumps (tasks_*, edges_*, passes_* CSV files), the
graphs' dependencies as dumped or rebuilt by the engine's rules, and their check against the
Graphviz files of `--dump-graph`."""
import csv
import glob
import os
import re
from collections import defaultdict

import numpy as np


STEP_RE = re.compile(
    r"^step\s+(\d+)\s+t=(\S+)\s+dt=(\S+)\s+updated\s+(\d+)/(\d+)\s+(\S+) s/step\s+ETA\s+\S+\s+tasks\s+(\d+)\s+"
    r"busy\s+(\d+)%\s+rebuild\s+(\S+) s(.*)$")


# ------------------------------------------------------------------------------------------
# run.log
def read_log(run):
    steps, threads, scene = {}, None, None
    snapshot_pending = False
    with open(os.path.join(run, "run.log")) as f:
        for line in f:
            m = STEP_RE.match(line)
            if m:
                k = int(m.group(1))
                steps[k] = dict(step=k, t=float(m.group(2)), updated=int(m.group(4)), total=int(m.group(5)),
                                wall=float(m.group(6)), tasks=int(m.group(7)), busy_log=int(m.group(8)) / 100,
                                rebuild=float(m.group(9)), rebuilt="rebuilt" in m.group(10),
                                snapshot=snapshot_pending)
                snapshot_pending = False
                continue
            if line.startswith("snapshot ") and steps:  # snapshot_0000 is written before step 1
                snapshot_pending = True
            m = re.match(r"\s+threads (\d+)", line)
            if m and threads is None:
                threads = int(m.group(1))
            if line.startswith("scene ") and scene is None:
                scene = line.split()[1]
    return steps, threads, scene


# ------------------------------------------------------------------------------------------
# task dumps
def read_tasks(path):
    types, ci, cj, thr, t0, t1 = [], [], [], [], [], []
    with open(path) as f:
        r = csv.reader(f)
        next(r)
        for row in r:
            types.append(row[0])
            ci.append(int(row[1]))
            cj.append(int(row[2]))
            thr.append(int(row[3]))
            t0.append(int(row[4]))
            t1.append(int(row[5]))
    return dict(type=types, ci=np.array(ci, dtype=np.int64), cj=np.array(cj, dtype=np.int64),
                thread=np.array(thr, dtype=np.int64), start=np.array(t0, dtype=np.int64),
                end=np.array(t1, dtype=np.int64))


# Stage of each type in its graph: edges go from a lower stage to a higher one only.
DENSITY_STAGE = {"sph_density_init": 0, "grav_multipoles": 0, "grav_gather": 0,
                 "sph_density": 1, "sph_ghost": 2}
FORCE_STAGE = {"init_forces": 0, "grav_seed": 1, "sph_force": 2, "grav_walk": 2,
               "grav_direct": 2, "kick2": 3, "timestep": 4, "global_timestep": 5, "sph_limiter": 6,
               "kick1": 7}
PER_CELL = {"sph_density_init", "sph_ghost", "init_forces", "kick2", "timestep", "kick1", "grav_seed"}
FORCE_LOCKS = {"sph_force", "grav_walk", "grav_direct"}
LIMITER_LOCKS = {"sph_limiter"}


def rebuild_edges(tk):
    """Dependencies (src, dst) and writes (task, cell) of one recorded graph, by the engine's rules."""
    types, ci, cj = tk["type"], tk["ci"], tk["cj"]
    n = len(types)
    own = defaultdict(dict)  # per-cell task of each per-cell type: own[type][cell] = id
    for t in range(n):
        if types[t] in PER_CELL:
            own[types[t]][int(ci[t])] = t
    init, ghost = own["sph_density_init"], own["sph_ghost"]
    begin, end, tstep, kick1 = own["init_forces"], own["kick2"], own["timestep"], own["kick1"]
    seed = own["grav_seed"]
    glob_dt = [t for t in range(n) if types[t] == "global_timestep"]
    src, dst, writes = [], [], []

    def edge(a, b):
        src.append(a)
        dst.append(b)

    for t in range(n):
        ty, a, b = types[t], int(ci[t]), int(cj[t])
        # An SPH leaf task also waits for its neighbour leaves' init (and, for the force, their
        # init_forces and kick2 wait the other way); the dump does not name the neighbours, so
        # only the leaf's own edges are rebuilt: the prediction is optimistic by that much.
        if ty == "sph_density":
            if a in init:
                edge(init[a], t)
            if a in ghost:
                edge(t, ghost[a])
            writes.append((t, a))
        elif ty in ("sph_force", "grav_walk", "grav_direct") or (
                ty not in FORCE_STAGE and ty not in DENSITY_STAGE and a >= 0 and b < 0 and a in begin):
            if a in begin:
                edge(begin[a], t)
                edge(t, end[a])
            writes.append((t, a))
            if ty in ("grav_walk", "grav_direct") and a in seed:
                edge(seed[a], t)
        elif ty == "sph_limiter":
            if a in tstep:
                edge(tstep[a], t)
            if a in kick1:
                edge(t, kick1[a])
            writes.append((t, a))
        elif ty == "kick2":
            if a in begin:
                edge(begin[a], t)
            if a in tstep:
                edge(t, tstep[a])
        elif ty == "kick1":
            if a in tstep:
                edge(tstep[a], t)
        elif ty == "global_timestep":
            pass
    for g in glob_dt:
        for c, t in tstep.items():
            edge(t, g)
        for c, t in kick1.items():
            edge(g, t)
    return np.array(src, dtype=np.int64), np.array(dst, dtype=np.int64), writes


def read_graph_edges(path):
    """edges_STEP_PHASE.csv (the engine's dump of the graph): dependencies and resource writes."""
    src, dst, writes = [], [], []
    with open(path) as f:
        r = csv.reader(f)
        next(r)
        for kind, a, b in r:
            if kind == "dependency":
                src.append(int(a))
                dst.append(int(b))
            elif kind == "write":
                writes.append((int(a), int(b)))
    return np.array(src, dtype=np.int64), np.array(dst, dtype=np.int64), writes


def read_passes(path):
    """passes_STEP.csv: the step's passes outside the graphs (Scheduler::for_each), in ns."""
    work = span = longest = 0.0
    count = 0
    with open(path) as f:
        r = csv.DictReader(f)
        for row in r:
            work += float(row["work_ns"])
            span += float(row["end_ns"]) - float(row["start_ns"])
            longest += float(row["longest_ns"])
            count += 1
    return dict(work=work, span=span, longest=longest, count=count)


def read_dot_edges(path):
    solid = set()
    with open(path) as f:
        for line in f:
            m = re.match(r"\s*t(\d+) -> t(\d+)(.*);", line)
            if m and "dashed" not in m.group(3):
                solid.add((int(m.group(1)), int(m.group(2))))
    return solid


def check_against_dot(run):
    out = []
    for dot in sorted(glob.glob(os.path.join(run, "graph_*_*.dot"))):
        m = re.search(r"graph_(\d+)_(\w+)\.dot$", dot)
        csvp = os.path.join(run, "tasks_%s_%s.csv" % (m.group(1), m.group(2)))
        if not os.path.exists(csvp):
            continue
        tk = read_tasks(csvp)
        src, dst, _ = rebuild_edges(tk)
        mine = set(zip(src.tolist(), dst.tolist()))
        theirs = read_dot_edges(dot)
        out.append("%s: %d dependencies in the dot, %d rebuilt, %d missing, %d extra" %
                   (os.path.basename(dot), len(theirs), len(mine), len(theirs - mine), len(mine - theirs)))
    return out
