"""task_profile.py: the perf helpers (optional inputs): context switches (--switches, the
off-CPU intervals of each thread, a graph's alignment to them) and the folded profile (--fold,
serial time by function)."""
import os
import re
import sys
from collections import Counter

import numpy as np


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
