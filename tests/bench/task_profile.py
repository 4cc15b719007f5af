#!/usr/bin/python3
"""Speed-up predicted by a run's task dumps (issue 12 (c)).

    task_profile.py RUN_DIR[:NAME] [RUN_DIR[:NAME] ...] [--out DIR] [--p 1,2,16,64,128]

Optional inputs in RUN_DIR, from `perf record -k CLOCK_MONOTONIC --switch-events -F 99
--call-graph dwarf,8192 -o perf.data banyan run ...`:
    perf script -F comm,pid,tid,period,ip,sym -i perf.data | task_profile.py --fold > perf.folded
    perf script --show-switch-events --ns -F comm,pid,tid,time -i perf.data \
        | task_profile.py --switches > switches.txt
    (and clock_offset_ns.txt: CLOCK_REALTIME - CLOCK_MONOTONIC in ns, taken after the run)
perf.folded gives the serial code by function and the cost of the dump's own CSV writing;
switches.txt the time each thread was off its CPU, to remove preemption by other jobs.

A run made with `-P Scheduler:dump_tasks:N` writes, every N steps, tasks_STEP_PHASE.csv: one row
per task of each of the step's graphs (density and its reruns, force, kick, the drift graphs;
type, cell_i, cell_j, thread, start_ns, end_ns; times from the start of that graph's run);
edges_STEP_PHASE.csv, that graph's dependencies and resource writes as the engine built them;
and passes_STEP.csv, the step's passes outside the graphs (Scheduler::for_each: the rebuild's,
the bounds', the pair searches'), each with its pieces' summed and longest durations. Dumps
without edges files (older runs): the dependencies are rebuilt from the rules of
Engine::run_force_graph, Sph::add_*tasks and SelfGravity::add_*tasks (same type names, same
cells), and checked against the Graphviz file of `--dump-graph` (graph_1_*.dot) when there.

Per sampled step k (run.log gives every step's wall time, rebuild time and updated count):
  W_k   sum of the task durations of the recorded graphs and of the passes' pieces (the
        parallel work);
  span  the graphs' and passes' wall times;
  S_k   wall_k - sum of spans - the dump's own CSV writing (dump_STEP.csv, the engine's own
        measure; for older dumps perf's, else not removed):
        the code outside the recorded graphs and passes, of which R_k is counted to the rebuild
        (at most refresh_space's time in run.log) and S1_k is the rest (graph building and
        finalisation, the per-step bookkeeping, statistics rows);
  C_k   sum over the graphs and passes (a barrier separates them) of max(longest dependency
        chain, longest chain through one resource's writers), a pass's longest piece: a lower
        bound of the span on infinitely many threads with the measured durations. C_max_task
        (the longest single task) is the weakest bound, given for comparison.
  T_k(p) = S_k + max(W_k/p, C_k)  (lower bound; Brent's upper bound S_k + W_k/p + C_k also given)
Over the run: the steps are grouped by updated count (factors of 4), the steps that rebuilt in
groups of their own, and a sampled step stands for its group's wall time (a ratio estimator);
groups without a sample join the nearest group of the same kind that has one. Dumps without
passes files (older runs): every step's rebuild is counted whole, as serial, from run.log, and
the groups are of wall time outside rebuilds.
Step 0 (the initial forces, not a step of run.log) and steps that wrote a snapshot are left out.

De-preempted figures (with switches.txt): each graph's start is placed on CLOCK_MONOTONIC where
no task of a thread starts or ends while that thread is off its CPU (searched around the dump
file's mtime); each task's duration loses the off-CPU time of its thread inside it (W, C), and
the serial time the main thread's off-CPU share in the step's serial windows (S).
"""
import csv
import glob
import math
import os
import re
import sys
from collections import Counter, defaultdict

import numpy as np

P_DEFAULT = [1, 2, 16, 64, 128]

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


def stage_of(ty):
    if ty in DENSITY_STAGE:
        return DENSITY_STAGE[ty]
    if ty in FORCE_STAGE:
        return FORCE_STAGE[ty]
    return 2  # an unknown per-leaf force-like task (external potential)


def longest_path(tk, d, src, dst):
    """Longest chain of task durations d along the dependencies (stages give a topological order)."""
    n = len(d)
    if n == 0:
        return 0.0
    stage = np.array([stage_of(t) for t in tk["type"]])
    if len(src) and np.any(stage[src] >= stage[dst]):
        raise RuntimeError("an edge does not go to a later stage")
    ef = d.copy()
    order = np.argsort(stage[dst], kind="stable") if len(dst) else np.array([], dtype=np.int64)
    src, dst = src[order], dst[order]
    for s in np.unique(stage):
        sel = stage[dst] == s
        if not np.any(sel):
            continue
        best = np.zeros(n)
        np.maximum.at(best, dst[sel], ef[src[sel]])
        touched = np.unique(dst[sel])
        ef[touched] = d[touched] + best[touched]
    return float(ef.max())


def lock_bound(tk, d, writes):
    """Longest chain through one cell: its locked tasks run one at a time, between its own
    per-cell tasks where the dependencies put them there (see rebuild_edges)."""
    types, ci = tk["type"], tk["ci"]
    locked = defaultdict(float)
    for t, c in writes:
        locked[c] += d[t]
    own = defaultdict(float)
    has = defaultdict(set)
    for t in range(len(types)):
        if types[t] in PER_CELL and types[t] != "grav_seed":
            own[int(ci[t])] += d[t]
            has[int(ci[t])].add(types[t])
    best = 0.0
    for c, w in locked.items():
        # A cell with its per-cell tasks: every task locking it sits between them (density:
        # init .. ghost; force: init_forces .. kick2 .. timestep .. kick1).
        best = max(best, w + (own[c] if ("sph_density_init" in has[c] or "init_forces" in has[c]) else 0.0))
    return best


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


def longest_path_dumped(d, src, dst):
    """Longest chain of durations d along the dumped dependencies (Kahn's topological order)."""
    n = len(d)
    if n == 0:
        return 0.0
    succ = [[] for _ in range(n)]
    indeg = np.zeros(n, dtype=np.int64)
    for a, b in zip(src.tolist(), dst.tolist()):
        succ[a].append(b)
        indeg[b] += 1
    ef = d.astype(np.float64).copy()  # earliest finish
    ready = [t for t in range(n) if indeg[t] == 0]
    seen = 0
    while ready:
        t = ready.pop()
        seen += 1
        for u in succ[t]:
            if ef[t] + d[u] > ef[u]:
                ef[u] = ef[t] + d[u]
            indeg[u] -= 1
            if indeg[u] == 0:
                ready.append(u)
    if seen != n:
        raise RuntimeError("the dumped dependencies have a cycle")
    return float(ef.max())


def lock_bound_dumped(d, writes):
    """Longest chain through one resource: its writers run one at a time."""
    locked = defaultdict(float)
    for t, r in writes:
        locked[r] += d[t]
    return max(locked.values(), default=0.0)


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


# ------------------------------------------------------------------------------------------
# Context switches (optional): the time each task's thread was off its CPU
def switches(stream):
    """perf script --show-switch-events --ns -F comm,pid,tid,time -> 'pid tid out_ns in_ns preempt'."""
    out_at = {}
    for line in stream:
        if "PERF_RECORD_SWITCH" not in line or "CPU_WIDE" in line:
            continue
        m = re.match(r"^\s*\S+\s+(\d+)/(\d+)\s+(\d+)\.(\d+):\s+PERF_RECORD_SWITCH (OUT|IN)\s*(preempt)?", line)
        if not m:
            continue
        pid, tid = int(m.group(1)), int(m.group(2))
        t = int(m.group(3)) * 1000000000 + int(m.group(4).ljust(9, "0")[:9])
        if m.group(5) == "OUT":
            out_at[tid] = (t, 1 if m.group(6) else 0)
        elif tid in out_at:
            t_out, pre = out_at.pop(tid)
            sys.stdout.write("%d %d %d %d %d\n" % (pid, tid, t_out, t, pre))


class OffCpu:
    """Off-CPU intervals of one thread (CLOCK_MONOTONIC ns, sorted, disjoint)."""

    def __init__(self, out, inn, pre):
        o = np.argsort(out)
        self.out, self.inn, self.pre = out[o], inn[o], pre[o]
        self.cum = np.concatenate([[0], np.cumsum(self.inn - self.out)])
        pl = np.where(self.pre == 1, self.inn - self.out, 0)
        self.cum_pre = np.concatenate([[0], np.cumsum(pl)])

    def inside(self, t):
        """Which times fall strictly inside an off interval."""
        i = np.searchsorted(self.out, t, side="right") - 1
        ok = i >= 0
        res = np.zeros(len(t), dtype=bool)
        res[ok] = t[ok] < self.inn[i[ok]]
        return res

    def off_before(self, t, preempt_only=False):
        """Total off time before each t."""
        cum = self.cum_pre if preempt_only else self.cum
        i = np.searchsorted(self.out, t, side="right") - 1
        res = np.zeros(len(t), dtype=np.float64)
        ok = i >= 0
        ii = i[ok]
        part = np.minimum(t[ok], self.inn[ii]) - self.out[ii]
        if preempt_only:
            part = np.where(self.pre[ii] == 1, part, 0)
        res[ok] = cum[ii] + part
        return res

    def off_between(self, a, b, preempt_only=False):
        return self.off_before(np.asarray(b, dtype=np.int64), preempt_only) - \
            self.off_before(np.asarray(a, dtype=np.int64), preempt_only)


def read_switches(run):
    path = os.path.join(run, "switches.txt")
    if not os.path.exists(path):
        return None
    x = np.loadtxt(path, dtype=np.int64, ndmin=2)
    if len(x) == 0:
        return None
    pids, counts = np.unique(x[:, 0], return_counts=True)
    pid = pids[np.argmax(counts)]
    x = x[x[:, 0] == pid]
    by_tid = {}
    first = {}
    for tid in np.unique(x[:, 1]):
        y = x[x[:, 1] == tid]
        by_tid[int(tid)] = OffCpu(y[:, 2], y[:, 3], y[:, 4])
        first[int(tid)] = int(y[:, 2].min())
    # Thread 0 of the scheduler is the main thread (tid == pid); the workers in order of creation.
    # Threads that are no workers (none here: banyan starts its pool first) would need matching.
    workers = sorted((t for t in by_tid if t != pid), key=lambda t: first[t])
    off = os.path.join(run, "clock_offset_ns.txt")
    realtime_minus_mono = int(open(off).read()) if os.path.exists(off) else \
        __import__("time").clock_gettime_ns(0) - __import__("time").clock_gettime_ns(1)
    return dict(threads=[by_tid[int(pid)]] + [by_tid[t] for t in workers], offset=realtime_minus_mono)


def align(tk, sw, guess, before, after):
    """Graph start (monotonic ns) at which no task starts or ends while its thread is off its CPU;
    searched in [guess - before, guess + after]. Returns (t0, events inside off intervals, of n)."""
    rng = np.random.default_rng(1)
    ev, who = [], []
    for k in np.unique(tk["thread"]):
        sel = tk["thread"] == k
        if k >= len(sw["threads"]):
            continue
        e = np.concatenate([tk["start"][sel], tk["end"][sel]])
        ev.append(e)
        who.append(int(k))

    def score(offs, limit):
        # Ties (a graph with no switch near it) go to the offset nearest the guess: 1 per second.
        tot = np.abs(offs - guess).astype(np.float64) * 1e-9
        for e, k in zip(ev, who):
            if len(e) > limit:
                e = rng.choice(e, limit, replace=False)
            th = sw["threads"][k]
            for j, o in enumerate(offs):
                tot[j] += np.count_nonzero(th.inside(e + o))
        return tot

    offs = np.arange(guess - before, guess + after, 50000, dtype=np.int64)
    sc = score(offs, 3000)
    best = offs[np.argmin(sc)]
    plateau = 50000 * int(np.count_nonzero(np.floor(sc) == np.floor(sc.min())))
    offs = np.arange(best - 100000, best + 100000, 1000, dtype=np.int64)
    sc = score(offs, 30000)
    best = offs[np.argmin(sc)]
    offs = np.arange(best - 2000, best + 2000, 20, dtype=np.int64)
    sc = score(offs, 200000)
    t0 = int(offs[int(np.argmin(sc))])
    bad = sum(int(np.count_nonzero(sw["threads"][k].inside(e + t0))) for e, k in zip(ev, who))
    return t0, bad, sum(len(e) for e in ev), plateau


def profile_graph(path, sw=None):
    tk = read_tasks(path)
    d = (tk["end"] - tk["start"]).astype(np.float64)
    # The graph's own edges when the engine dumped them (edges_STEP_PHASE.csv), else rebuilt.
    edges = os.path.join(os.path.dirname(path), os.path.basename(path).replace("tasks_", "edges_", 1))
    dumped = os.path.exists(edges)
    if dumped:
        src, dst, writes = read_graph_edges(edges)
        dag = lambda dd: longest_path_dumped(dd, src, dst)
        lock = lambda dd: lock_bound_dumped(dd, writes)
    else:
        src, dst, writes = rebuild_edges(tk)
        dag = lambda dd: longest_path(tk, dd, src, dst)
        lock = lambda dd: lock_bound(tk, dd, writes)
    by_type = defaultdict(float)
    for ty, x in zip(tk["type"], d):
        by_type[ty] += x
    imax = int(np.argmax(d)) if len(d) else 0
    g = dict(tasks=len(d), work=float(d.sum()), span=float(tk["end"].max()) if len(d) else 0.0,
             max_task=float(d.max()) if len(d) else 0.0, max_task_type=tk["type"][imax] if len(d) else "",
             dag=dag(d), lock=lock(d), by_type=by_type, dumped_edges=dumped)
    if sw is None or not len(d):
        return g
    # The file's mtime is a little after the graph's end (records kept, CSV formatted and written).
    mtime = os.stat(path).st_mtime_ns - sw["offset"]
    # mtime comes from the kernel's coarse clock (a tick, <= 4 ms, late), after the graph's end
    # and the records' processing and writing (~0.4 us per row, twice that or more when preempted).
    guess = mtime + 5000000 - int(g["span"])
    t0, bad, nev, plateau = align(tk, sw, guess, 200000000 + 8000 * len(d), 10000000)
    off = np.zeros(len(d))
    pre_span = 0.0
    for k in np.unique(tk["thread"]):
        sel = tk["thread"] == k
        th = sw["threads"][int(k)]
        off[sel] = th.off_between(t0 + tk["start"][sel], t0 + tk["end"][sel])
    for th in sw["threads"]:
        pre_span += float(th.off_between([t0], [t0 + int(g["span"])], preempt_only=True)[0])
    dc = np.maximum(d - off, 0.0)
    g.update(t0=t0, bad_events=bad, events=nev, plateau=plateau, align_lag=mtime - (t0 + g["span"]), work_cpu=float(dc.sum()),
             max_task_cpu=float(dc.max()), dag_cpu=dag(dc), lock_cpu=lock(dc),
             preempted_in_span=pre_span)
    return g


# ------------------------------------------------------------------------------------------
# perf profile (optional): serial time by function
def fold(stream):
    """perf script -F comm,pid,tid,period,ip,sym -> 'main|worker<TAB>root;..;leaf<TAB>ns' lines (the
    samples' periods summed: CPU nanoseconds with the cpu-clock event)."""
    counts = Counter()
    head, frames = None, []

    def flush():
        if head is None:
            return
        pid, tid, period = head
        counts[("main" if pid == tid else "worker", ";".join(reversed(frames)))] += period

    for line in stream:
        if not line.strip():
            flush()
            head, frames = None, []
            continue
        if not line.startswith((" ", "\t")):
            flush()
            frames = []
            m = re.match(r"^\S+\s+(\d+)/(\d+)\s+(\d+)", line)
            head = (int(m.group(1)), int(m.group(2)), int(m.group(3))) if m else None
            continue
        parts = line.strip().split(None, 1)
        sym = parts[1] if len(parts) > 1 else "?"
        sym = re.sub(r"\+0x[0-9a-f]+$", "", sym.replace(" (inlined)", ""))
        frames.append(sym)
    flush()
    for (who, chain), c in counts.most_common():
        sys.stdout.write("%s\t%s\t%d\n" % (who, chain, c))


def short(sym):
    s = re.sub(r"\(anonymous namespace\)::", "", sym)
    lam = re.search(r"\{lambda\(([^)]*)\)#(\d+)\}", s)
    base = re.sub(r"<.*>", "", re.sub(r"\(.*", "", s))  # drop arguments and templates
    base = base.split("::")[-1] if "::" in base else base
    if lam:
        inner = re.sub(r"\(.*", "", s.split("::{lambda")[0]).split("::")[-1]
        return "%s:lambda#%s" % (inner, lam.group(2))
    return base


SERIAL_NAMES = [  # (label, substring of a frame): the last of these found in a chain names it
    ("dump: write_task_csv", "write_task_csv"),
    ("graph finalize (order, priorities)", "TaskGraph::finalize"),
    ("scheduler prepare", "Scheduler::Impl::prepare"),
]


def read_folded(path):
    """Main-thread samples by what they ran: tasks of a graph, or serial code by function."""
    serial, graph, outside, leaf = Counter(), Counter(), Counter(), Counter()
    total_main = total_worker = 0
    dump = 0
    with open(path) as f:
        for line in f:
            who, chain, c = line.rstrip("\n").split("\t")
            c = int(c)
            frames = chain.split(";")
            if who != "main":
                total_worker += c
                continue
            total_main += c
            if not any("Engine::one_step" in x for x in frames):
                names = [short(x) for x in frames if "banyan::" in x]
                names = [x for x in names if x not in ("command_run", "run", "main")]
                outside[names[0] if names else short(frames[-1])] += c
                continue
            if any("write_task_csv" in x for x in frames):
                dump += c
                continue
            in_tasks = any("Scheduler::Impl::work" in x for x in frames)
            if in_tasks:
                graph["drift graph" if any("drift_leaves" in x for x in frames) else "recorded graphs"] += c
                continue
            i = next(k for k, x in enumerate(frames) if "Engine::one_step" in x)
            below = [short(x) for x in frames[i + 1:] if "banyan::" in x]
            label = None
            for name, sub in SERIAL_NAMES:
                if any(sub in x for x in frames):
                    label = name
            if label is None:
                label = " > ".join(below[:2]) if below else "one_step (inlined)"
            serial[label] += c
            leaf[short(frames[-1])] += c
    return dict(serial=serial, leaf=leaf, graph=graph, outside=outside, dump=dump, main=total_main,
                worker=total_worker)


# ------------------------------------------------------------------------------------------
def strata_weights(steps, sampled, rebuilds_sampled=False):
    """Ratio-estimator weights: a sampled step stands for its group's wall time outside rebuilds
    (run.log gives every step's rebuild time, counted exactly). rebuilds_sampled: the dumps hold
    the rebuilds' own passes and drift graphs, so a rebuild is sampled as any step is: steps that
    rebuilt form groups of their own and a sampled one stands for their whole wall time."""
    def group(u, rebuilt=False):
        g = int(math.floor(math.log(max(u, 1), 4)))
        return (rebuilt and rebuilds_sampled, g)

    def aux(s):
        wall = s["wall"] - s.get("dump_s", 0.0)  # a sampled step's time without its dump writing
        return max(wall if rebuilds_sampled else wall - s["rebuild"], 1e-9)

    def key(s):
        return group(s["updated"], s["rebuilt"])

    wall_of = defaultdict(float)
    for s in steps.values():
        wall_of[key(s)] += aux(s)
    sampled_wall = defaultdict(float)
    for k in sampled:
        sampled_wall[key(steps[k])] += aux(steps[k])
    have = sorted(sampled_wall)
    target = defaultdict(float)
    for g, w in wall_of.items():
        # The nearest sampled group of the same kind (rebuilt or not) if there is one.
        near = min(have, key=lambda h: (h[0] != g[0], abs(h[1] - g[1]), h))
        target[near] += w
    return {k: target[key(steps[k])] / sampled_wall[key(steps[k])] for k in sampled}


def analyse(run, name, ps):
    steps_all, threads, scene = read_log(run)
    files = defaultdict(dict)
    for p in glob.glob(os.path.join(run, "tasks_*.csv")):
        m = re.search(r"tasks_(\d+)(?:_(\w+))?\.csv$", p)
        files[int(m.group(1))][m.group(2) or "all"] = p
    dump_every = None
    up = os.path.join(run, "used_parameters.yml")
    if os.path.exists(up):
        txt = open(up).read()
        m = re.search(r"dump_tasks:\s*(\d+)", txt)
        dump_every = int(m.group(1)) if m else None
    # Steps that wrote a snapshot (the run's last) carry its I/O: left out, as step 0.
    left_out = [k for k, s in steps_all.items() if s["snapshot"]]
    steps = {k: s for k, s in steps_all.items() if not s["snapshot"]}
    sampled = sorted(k for k in files if k in steps)
    perf = None
    pf = os.path.join(run, "perf.folded")
    if os.path.exists(pf):
        perf = read_folded(pf)
    sw = read_switches(run)
    rows = []
    for k in sampled:
        gs = {ph: profile_graph(p, sw) for ph, p in sorted(files[k].items())}
        s = steps[k]
        # The step's passes outside the graphs (the rebuild's, the bounds', the searches'), when
        # dumped: their pieces are parallel work, their longest pieces part of the critical path.
        pp = os.path.join(run, "passes_%d.csv" % k)
        passes = read_passes(pp) if os.path.exists(pp) else dict(work=0.0, span=0.0, longest=0.0, count=0)
        work = sum(g["work"] for g in gs.values()) + passes["work"]
        span = sum(g["span"] for g in gs.values()) + passes["span"]
        c = sum(max(g["dag"], g["lock"]) for g in gs.values()) + passes["longest"]
        ntasks = sum(g["tasks"] for g in gs.values())
        rows.append(dict(step=k, t=s["t"], updated=s["updated"], total=s["total"], wall=s["wall"], tasks=ntasks,
                         passes=passes["count"], W_passes=passes["work"] * 1e-9, span_passes=passes["span"] * 1e-9,
                         edges_dumped=all(g["dumped_edges"] for g in gs.values()),
                         W=work * 1e-9, span=span * 1e-9, C=c * 1e-9,
                         C_dag=sum(g["dag"] for g in gs.values()) * 1e-9,
                         C_lock=sum(g["lock"] for g in gs.values()) * 1e-9,
                         C_max_task=sum(g["max_task"] for g in gs.values()) * 1e-9,
                         rebuild=s["rebuild"], graphs=gs))
    # The dump's CSV writing, from perf: seconds per row written, removed from each sampled step.
    dump_per_row = 0.0
    rows_written = 0  # every dump written inside a step (perf's samples cover them all)
    for k, fs in files.items():
        if k in steps_all:
            for p in fs.values():
                with open(p, "rb") as f:
                    rows_written += sum(1 for _ in f) - 1
    if perf and perf["dump"] and rows_written:
        dump_per_row = perf["dump"] * 1e-9 / rows_written  # CPU seconds per row
    for r in rows:
        # The engine's own measure of its dump writing when there (dump_STEP.csv), else perf's.
        dp = os.path.join(run, "dump_%d.csv" % r["step"])
        if os.path.exists(dp):
            with open(dp) as f:
                r["dump_s"] = float(list(csv.DictReader(f))[0]["write_ns"]) * 1e-9
        else:
            r["dump_s"] = dump_per_row * r["tasks"]
        steps[r["step"]]["dump_s"] = r["dump_s"]  # the sampled step's own wall, for the weights
        r["S"] = max(r["wall"] - r["span"] - r["dump_s"], 0.0)
        r["R"] = min(r["rebuild"], r["S"])  # the rebuild (refresh_space), part of S
        r["S1"] = r["S"] - r["R"]
        r["busy_graph"] = r["W"] / (threads * r["span"]) if r["span"] > 0 else 0
        r["busy_step"] = r["W"] / (threads * (r["wall"] - r["dump_s"]))
        gs = sorted((g for g in r["graphs"].values() if "t0" in g), key=lambda g: g["t0"])
        if sw and len(gs) == len(r["graphs"]):
            # De-preempted: task durations less the time their thread was off its CPU; serial
            # time less the main thread's off-CPU share in the step's serial windows (all of the
            # time outside graphs is put before the first graph, but for the gaps between graphs).
            main = sw["threads"][0]
            serial_wall = (r["wall"] - r["span"]) * 1e9
            gaps = [(a["t0"] + a["span"], b["t0"]) for a, b in zip(gs, gs[1:])]
            gap_len = sum(max(b - a, 0) for a, b in gaps)
            windows = [(gs[0]["t0"] - max(serial_wall - gap_len, 0), gs[0]["t0"])] + gaps
            length = sum(max(b - a, 0) for a, b in windows)
            off = sum(float(main.off_between([int(a)], [int(b)])[0]) for a, b in windows if b > a)
            r["serial_off"] = off / length if length > 0 else 0.0
            r["W_cpu"] = sum(g["work_cpu"] for g in gs) * 1e-9
            r["C_cpu"] = sum(max(g["dag_cpu"], g["lock_cpu"]) for g in gs) * 1e-9
            r["C_max_task_cpu"] = sum(g["max_task_cpu"] for g in gs) * 1e-9
            r["S_cpu"] = r["S"] * (1 - r["serial_off"])
            r["R_cpu"] = r["R"] * (1 - r["serial_off"])
            r["S1_cpu"] = r["S_cpu"] - r["R_cpu"]
            r["preempted"] = sum(g["preempted_in_span"] for g in gs) * 1e-9
            # Busy: task CPU time over the thread-time the graphs had a CPU (idle sleeps count).
            r["busy_cpu"] = r["W_cpu"] / max(threads * r["span"] - r["preempted"], 1e-12)
            r["align_bad"] = sum(g["bad_events"] for g in gs)
            r["align_events"] = sum(g["events"] for g in gs)
            r["align_lag"] = max(g["align_lag"] for g in gs) * 1e-9
            r["align_lag_min"] = min(g["align_lag"] for g in gs) * 1e-9
            r["ambiguous_work"] = sum(g["work"] for g in gs if g["plateau"] > 1000000) * 1e-9
    # Dumps that hold the passes outside the graphs (passes_STEP.csv) hold the rebuilds' too.
    rebuilds_sampled = bool(rows) and all(r["passes"] > 0 for r in rows) and any(
        r["rebuild"] > 0 for r in rows)
    w = strata_weights(steps, sampled, rebuilds_sampled)
    for r in rows:
        r["weight"] = w[r["step"]]
        r["weight_naive"] = dump_every or 1
    cpu = bool(rows) and all("W_cpu" in r for r in rows)
    return dict(name=name, run=run, scene=scene, threads=threads, steps=steps, left_out=left_out,
                rows=rows, ps=ps, perf=perf, dump_per_row=dump_per_row, dump_every=dump_every,
                rebuilds_sampled=rebuilds_sampled,
                dot=check_against_dot(run), cpu=cpu)


def fields(cpu):
    return ("W_cpu", "S_cpu", "S1_cpu", "R_cpu", "C_cpu", "C_max_task_cpu") if cpu else \
        ("W", "S", "S1", "R", "C", "C_max_task")


def T(r, p, brent=False, cpu=False):
    W, S, _, _, C, _ = fields(cpu)
    return r[S] + (r[W] / p + r[C] if brent else max(r[W] / p, r[C]))


def summary(a, weight="weight", cpu=False):
    """Per-step means over the run. With the ratio weights every step's rebuild is counted from
    run.log and the sample stands for the rest; with weight_naive a sampled step counts N times.
    cpu: the de-preempted durations (rebuilds of steps not sampled scaled by the sampled steps'
    off-CPU share of their serial time)."""
    rows = a["rows"]
    W, S, S1, R, C, CM = fields(cpu)
    ws = np.array([r[weight] for r in rows])
    naive = weight == "weight_naive"
    nsteps = ws.sum() if naive else len(a["steps"])
    r_tot = sum(x["rebuild"] for x in a["steps"].values())
    if cpu:
        f = sum(r["serial_off"] * (r["wall"] - r["span"]) for r in rows) / sum(r["wall"] - r["span"] for r in rows)
        r_tot *= 1 - f
    if naive or a.get("rebuilds_sampled"):
        r_tot = float(np.dot(ws, [r[R] for r in rows]))

    def tot(f):
        return float(np.dot(ws, [f(r) for r in rows]))

    out = dict(W=tot(lambda r: r[W]) / nsteps, S1=tot(lambda r: r[S1]) / nsteps, R=r_tot / nsteps,
               C=tot(lambda r: r[C]) / nsteps, C_max_task=tot(lambda r: r[CM]) / nsteps,
               span=tot(lambda r: r["span"]) / nsteps, dump=tot(lambda r: r["dump_s"]) / nsteps)
    out["S"] = out["S1"] + out["R"]
    out["wall"] = out["S"] + out["span"]
    if cpu:
        pre = tot(lambda r: r["preempted"]) / nsteps
        out["busy_graph"] = out["W"] / (a["threads"] * out["span"] - pre)
        out["preempted"] = pre
        out["wall"] = out["S"] + out["span"] - pre / a["threads"]  # the step had the threads had their CPUs
    else:
        out["busy_graph"] = out["W"] / (a["threads"] * out["span"])
    out["busy_step"] = out["W"] / (a["threads"] * out["wall"])

    def t_of(p, brent=False):
        return (r_tot + tot(lambda r: r[S1] + (r[W] / p + r[C] if brent else max(r[W] / p, r[C])))) / nsteps

    out["T"] = {p: t_of(p) for p in a["ps"]}
    t1, t1b = t_of(1), t_of(1, True)
    out["speedup"] = {p: t1 / out["T"][p] for p in a["ps"]}
    out["speedup_brent"] = {p: t1b / t_of(p, True) for p in a["ps"]}
    out["speedup_amdahl"] = {p: t1 / ((r_tot + tot(lambda r: r[S1] + r[W] / p)) / nsteps) for p in a["ps"]}
    # What if the rebuild ran on all threads (R/p) as well as the graphs:
    out["speedup_parallel_rebuild"] = {
        p: t1 / ((r_tot / p + tot(lambda r: r[S1] + max(r[W] / p, r[C]))) / nsteps) for p in a["ps"]}
    out["steps"] = nsteps
    return out


def jackknife(a, cpu):
    """Leave-one-sampled-step-out standard error of the speed-ups (weights recomputed)."""
    rows = a["rows"]
    n = len(rows)
    if n < 3:
        return {p: float("nan") for p in a["ps"]}
    est = []
    for i in range(n):
        sub = [dict(r) for j, r in enumerate(rows) if j != i]
        w = strata_weights(a["steps"], [r["step"] for r in sub])
        for r in sub:
            r["weight"] = w[r["step"]]
        b = dict(a)
        b["rows"] = sub
        est.append(summary(b, cpu=cpu)["speedup"])
    return {p: math.sqrt((n - 1) / n * sum((e[p] - np.mean([x[p] for x in est])) ** 2 for e in est))
            for p in a["ps"]}


def write_csv(a, path):
    """One row per sampled step (as measured; *_cpu: de-preempted), then per-step means over the
    run and the speed-ups, as measured and (where context switches were recorded) de-preempted."""
    ps = a["ps"]
    keys = ["step", "t", "updated", "tasks", "weight", "wall", "W", "S", "R", "S1", "span", "C", "C_dag", "C_lock",
            "C_max_task", "dump_s", "busy_graph", "busy_step"]
    if a["cpu"]:
        keys += ["W_cpu", "S_cpu", "R_cpu", "S1_cpu", "C_cpu", "C_max_task_cpu", "serial_off", "preempted",
                 "busy_cpu", "align_bad", "align_events"]
    variants = [False, True] if a["cpu"] else [False]
    cols = ["variant"] + keys
    for cpu in variants:
        tag = "_cpu" if cpu else ""
        cols += ["T%s_%d" % (tag, p) for p in ps] + ["T%s_brent_%d" % (tag, p) for p in ps]
    with open(path, "w") as f:
        f.write(",".join(cols) + "\n")
        for r in a["rows"]:
            vals = ["step"] + [r[k] for k in keys]
            for cpu in variants:
                vals += [T(r, p, False, cpu) for p in ps] + [T(r, p, True, cpu) for p in ps]
            f.write(",".join(v if isinstance(v, str) else "%d" % v if isinstance(v, (int, np.integer))
                             else "%.6g" % v for v in vals) + "\n")
        for cpu in variants:
            sm = summary(a, cpu=cpu)
            tag = "_cpu" if cpu else ""
            name = "de-preempted" if cpu else "as measured"
            mean = {"variant": "mean_per_step " + name, "weight": sm["steps"], "wall": sm["wall"], "span": sm["span"],
                    "dump_s": sm["dump"], "busy_graph": sm["busy_graph"], "busy_step": sm["busy_step"]}
            for k in ("W", "S", "R", "S1", "C", "C_max_task"):
                mean[k + tag] = sm[k]
            speed = {"variant": "speedup " + name}
            for p in ps:
                mean["T%s_%d" % (tag, p)] = sm["T"][p]
                speed["T%s_%d" % (tag, p)] = sm["speedup"][p]
                speed["T%s_brent_%d" % (tag, p)] = sm["speedup_brent"][p]
            for d in (mean, speed):
                f.write(",".join("" if c not in d else d[c] if isinstance(d[c], str) else "%.6g" % d[c]
                                 for c in cols) + "\n")


def report_variant(a, cpu):
    ps = a["ps"]
    s = summary(a, cpu=cpu)
    sn = summary(a, "weight_naive", cpu=cpu)
    print("  -- %s" % ("de-preempted (each task less the time its thread was off its CPU)" if cpu
                       else "as measured (durations include the time the threads were preempted)"))
    print("  per step (mean over the run): T1=W+S %.4f s  W %.4f s  S %.4f s (rebuild %.4f + other %.4f)"
          "  C %.4f s (longest task only: %.4f)" % (s["W"] + s["S"], s["W"], s["S"], s["R"], s["S1"], s["C"],
                                                   s["C_max_task"]))
    if cpu:
        print("  busy: %.2f of the thread-time the graphs had a CPU (%.4f s/step preempted inside graphs)" %
              (s["busy_graph"], s["preempted"]))
    else:
        print("  busy: %.2f of %d threads inside the recorded graphs, %.2f over the step" %
              (s["busy_graph"], a["threads"], s["busy_step"]))
        if a["threads"] in s["T"]:
            print("  model at p=%d: %.4f s/step against %.4f measured (wall - dump)" %
                  (a["threads"], s["T"][a["threads"]], s["wall"]))
    print("  p        " + "".join("%9d" % p for p in ps))
    print("  T(p) [s] " + "".join("%9.4f" % s["T"][p] for p in ps))
    print("  speed-up " + "".join("%9.2f" % s["speedup"][p] for p in ps) + "   T(1)/T(p), T = S + max(W/p, C)")
    print("  Brent    " + "".join("%9.2f" % s["speedup_brent"][p] for p in ps) + "   (S + W/p + C)")
    print("  Amdahl   " + "".join("%9.2f" % s["speedup_amdahl"][p] for p in ps) + "   (S + W/p, C = 0)")
    print("  naive    " + "".join("%9.2f" % sn["speedup"][p] for p in ps) + "   (each sample = %s steps)" %
          a["dump_every"])
    jk = jackknife(a, cpu)
    a.setdefault("jackknife", {})[cpu] = jk
    print("  +-       " + "".join("%9.2f" % jk[p] for p in ps) + "   (jackknife over the sampled steps)")
    print("  if the rebuild ran on p threads: " + "".join("%9.2f" % s["speedup_parallel_rebuild"][p] for p in ps))
    if cpu and a["threads"] in s["T"]:
        print("  model at p=%d: %.4f s/step against %.4f (wall less the threads' preemption)" %
              (a["threads"], s["T"][a["threads"]], s["wall"]))
    print("  limits: T1/S = %.1f (without rebuilds T1/S1 = %.1f); T1/(S+C) = %.1f" %
          ((s["W"] + s["S"]) / s["S"], (s["W"] + s["S"]) / max(s["S1"], 1e-12),
           (s["W"] + s["S"]) / (s["S"] + s["C"])))
    return s


def report(a):
    steps = a["steps"]
    print("== %s (%s, %s; %d threads)" % (a["name"], a["run"], a["scene"], a["threads"]))
    print("  steps in run.log %d (left out: step 0 and %d with a snapshot: %s); sampled %d (every %s)" %
          (len(steps) + len(a["left_out"]), len(a["left_out"]), a["left_out"], len(a["rows"]), a["dump_every"]))
    tot_wall = sum(x["wall"] for x in steps.values())
    nreb = sum(1 for x in steps.values() if x["rebuilt"])
    print("  step wall in run.log: %.1f s over %d steps (%.4f s/step), of which rebuilds %.1f s (%d steps);"
          " the sample holds %.1f s" % (tot_wall, len(steps), tot_wall / len(steps),
                                        sum(x["rebuild"] for x in steps.values()), nreb,
                                        sum(r["wall"] for r in a["rows"])))
    for line in a["dot"]:
        print("  dependency check: " + line)
    if a["dump_per_row"]:
        print("  dump CSV writing (perf): %.2f us per task row, removed from S" % (a["dump_per_row"] * 1e6))
    if a["cpu"]:
        bad = sum(r["align_bad"] for r in a["rows"])
        ev = sum(r["align_events"] for r in a["rows"])
        print("  context switches aligned to the dumps: %d of %d task starts/ends fall while their thread is off"
              " its CPU; the dump files' mtime %.1f to %.1f ms after the graphs' end" %
              (bad, ev, 1e3 * min(r["align_lag_min"] for r in a["rows"]),
               1e3 * max(r["align_lag"] for r in a["rows"])))
        amb = sum(r["ambiguous_work"] for r in a["rows"]) / sum(r["W"] for r in a["rows"])
        print("  graphs whose alignment is not unique to 1 ms (no switch inside them): %.1f%% of the sampled work"
              % (100 * amb))
        print("  main thread off its CPU during the serial parts: %.0f%% (mean over the sampled steps)" %
              (100 * np.mean([r["serial_off"] for r in a["rows"]])))
    s = report_variant(a, False)
    if a["cpu"]:
        s = report_variant(a, True)
    # Where the work and the chains are.
    by_type, cp_type = defaultdict(float), Counter()
    for r in a["rows"]:
        for g in r["graphs"].values():
            for ty, x in g["by_type"].items():
                by_type[ty] += r["weight"] * x * 1e-9
            cp_type[("lock" if g["lock"] >= g["dag"] else "dag") + ":" + g["max_task_type"]] += 1
    totw = sum(by_type.values())
    print("  work by type: " + ", ".join("%s %.0f%%" % (t, 100 * x / totw)
                                        for t, x in sorted(by_type.items(), key=lambda kv: -kv[1])[:8]))
    print("  per graph, the bound that gives C (dag or lock) : type of the longest task: " +
          ", ".join("%s x%d" % kv for kv in cp_type.most_common(6)))
    cpu = a["cpu"]
    W, S, _, R, C, CM = fields(cpu)
    print("  per sampled step (%s):" % ("de-preempted" if cpu else "as measured"))
    print("  %6s %8s %7s %7s %7s %7s %7s %7s %7s %6s %7s %6s" %
          ("step", "updated", "weight", "wall", "W", "S", "rebuild", "C", "maxtsk", "busy", "T(128)", "x128"))
    for r in a["rows"]:
        print("  %6d %8d %7.1f %7.4f %7.4f %7.4f %7.4f %7.4f %7.4f %6.2f %7.4f %6.1f" %
              (r["step"], r["updated"], r["weight"], r["wall"], r[W], r[S], r[R], r[C], r[CM],
               r["busy_cpu" if cpu else "busy_graph"], T(r, 128, False, cpu), T(r, 1, False, cpu) / T(r, 128, False, cpu)))
    if a["perf"]:
        pf = a["perf"]
        n = pf["main"]
        ser = sum(pf["serial"].values())
        print("  perf, main thread CPU [s]: %.1f; in steps: tasks %.1f (of which drift graphs %.1f), serial %.1f,"
              " dump %.1f; outside steps %.1f" %
              (n * 1e-9, (pf["graph"]["recorded graphs"] + pf["graph"]["drift graph"]) * 1e-9,
               pf["graph"]["drift graph"] * 1e-9, ser * 1e-9, pf["dump"] * 1e-9, sum(pf["outside"].values()) * 1e-9))
        print("  serial code in steps by function (share of the serial samples):")
        for lab, c in pf["serial"].most_common(14):
            print("    %5.1f%%  %6.2f s  %s" % (100 * c / ser, c * 1e-9, lab))
        print("  serial code in steps by the function running (self time):")
        for lab, c in pf["leaf"].most_common(10):
            print("    %5.1f%%  %6.2f s  %s" % (100 * c / ser, c * 1e-9, lab))
        print("  outside steps: " + ", ".join("%s %.1f s" % (k, v * 1e-9) for k, v in pf["outside"].most_common(5)))
    print()
    return s


def plot(analyses, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(6.4, 4.8))
    pmax = max(max(a["ps"]) for a in analyses)
    pp = [int(x) for x in np.unique(np.round(np.geomspace(1, pmax, 40)).astype(int))]
    ax.plot(pp, pp, "k:", label="ideal")
    for a, col in zip(analyses, ["C0", "C1", "C2", "C3", "C4"]):
        a2 = dict(a)
        a2["ps"] = pp
        cpu = a["cpu"]
        s = summary(a2, cpu=cpu)
        what = " (de-preempted)" if cpu else ""
        ax.plot(pp, [s["speedup"][p] for p in pp], "-", color=col, label=a["name"] + what + ": S + max(W/p, C)")
        ax.plot(pp, [s["speedup_brent"][p] for p in pp], "--", color=col, label=a["name"] + what + ": S + W/p + C")
        if cpu:
            sr = summary(a2)
            ax.plot(pp, [sr["speedup"][p] for p in pp], "-", color=col, lw=0.7, alpha=0.5,
                    label=a["name"] + " as measured: S + max(W/p, C)")
        s0 = summary(a, cpu=cpu)
        ax.plot(a["ps"], [s0["speedup"][p] for p in a["ps"]], "o", color=col)
        for p in a["ps"]:
            if p >= 16:
                ax.annotate("%.1f" % s0["speedup"][p], (p, s0["speedup"][p]), textcoords="offset points",
                            xytext=(-8, 6), fontsize=7, color=col)
    ax.set_xscale("log", base=2)
    ax.set_yscale("log", base=2)
    ticks = [2 ** k for k in range(int(math.log2(pmax)) + 1)]
    ax.set_xticks(ticks, [str(t) for t in ticks])
    ax.set_yticks(ticks, [str(t) for t in ticks])
    ax.set_xlabel("threads p")
    ax.set_ylabel("predicted speed-up T(1)/T(p)")
    ax.set_title("Speed-up predicted from task dumps of 2-thread runs", fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def main(argv):
    if argv and argv[0] == "--fold":
        fold(sys.stdin)
        return 0
    if argv and argv[0] == "--switches":
        switches(sys.stdin)
        return 0
    out = os.path.dirname(os.path.abspath(__file__))
    ps = P_DEFAULT
    runs = []
    i = 0
    while i < len(argv):
        if argv[i] == "--out":
            out = argv[i + 1]
            i += 2
        elif argv[i] == "--p":
            ps = [int(x) for x in argv[i + 1].split(",")]
            i += 2
        else:
            runs.append(argv[i])
            i += 1
    if not runs:
        sys.stderr.write(__doc__)
        return 2
    analyses = []
    for spec in runs:
        run, _, name = spec.partition(":")
        name = name or os.path.basename(os.path.normpath(run))
        a = analyse(run, name, ps)
        if not a["rows"]:
            sys.stderr.write("%s: no task dump of a step\n" % run)
            continue
        report(a)
        write_csv(a, os.path.join(out, "task_profile_%s.csv" % name))
        analyses.append(a)
    print("%-24s %8s %8s %8s %8s %8s %5s %6s %6s %6s   (per step, s; speed-up S + max(W/p, C))" %
          ("scene", "steps", "T1", "S", "C", "W", "busy", "x16", "x64", "x128"))
    for a in analyses:
        for cpu in ([False, True] if a["cpu"] else [False]):
            s = summary(a, cpu=cpu)
            jk = a.get("jackknife", {}).get(cpu, {})
            print("%-24s %8s %8.4f %8.4f %8.4f %8.4f %5.2f %6.2f %6.2f %6.2f   +- %s" %
                  (a["name"] + (" de-preempted" if cpu else " as measured"),
                   "%d/%d" % (len(a["rows"]), len(a["steps"])), s["W"] + s["S"], s["S"], s["C"], s["W"],
                   s["busy_graph"], s["speedup"].get(16, float("nan")), s["speedup"].get(64, float("nan")),
                   s["speedup"].get(128, float("nan")),
                   "/".join("%.2f" % jk.get(p, float("nan")) for p in (16, 64, 128))))
    if analyses:
        plot(analyses, os.path.join(out, "task_profile.png"))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
