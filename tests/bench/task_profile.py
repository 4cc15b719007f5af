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

The code, in this folder: task_profile_dumps.py (run.log, the task dumps, the graphs' edges),
task_profile_perf.py (--fold, --switches and reading their output), task_profile_model.py (the
bounds, weights and T(p)), task_profile_report.py (CSV, report, plot); this file the command line.
"""
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.realpath(__file__)))

from task_profile_model import analyse, summary  # noqa: E402
from task_profile_perf import fold, switches  # noqa: E402
from task_profile_report import plot, report, write_csv  # noqa: E402


P_DEFAULT = [1, 2, 16, 64, 128]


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
    os.makedirs(out, exist_ok=True)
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
