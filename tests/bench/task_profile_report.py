"""task_profile.py: reporting: the per-step CSV file, the printed report of each run and the
plot of the predicted speed-ups."""
import math
from collections import Counter, defaultdict

import numpy as np

from task_profile_model import T, fields, jackknife, summary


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
