"""task_profile.py: the model: each graph's work, longest dependency chain and lock bound (as
measured and de-preempted), the sampled steps' W, S, C, the strata weights, T(p), the per-step
means over the run and their jackknife."""
import csv
import glob
import math
import os
import re
from collections import defaultdict

import numpy as np

from task_profile_dumps import (DENSITY_STAGE, FORCE_STAGE, PER_CELL, check_against_dot, read_graph_edges,
                                read_log, read_passes, read_tasks, rebuild_edges)
from task_profile_perf import align, read_folded, read_switches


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
