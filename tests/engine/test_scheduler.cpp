// Task graph and scheduler on synthetic graphs: every task once, dependencies and conflicts
// respected, no deadlock, errors that name their task, the check after each task,
// bitwise-reproducible sums in deterministic mode, and the dot / CSV writers.
#define BOOST_TEST_MODULE engine
#include <algorithm>
#include <array>
#include <atomic>
#include <boost/test/unit_test.hpp>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <future>
#include <numeric>
#include <random>
#include <sstream>
#include <thread>

#include "base/error.h"
#include "engine/scheduler.h"
#include "engine/task_graph.h"
#include "support/test_support.h"

using namespace banyan;
using namespace banyan::engine;

namespace {

constexpr int kThreadCounts[] = {1, 2, 4};

// Runs f on another thread; a run that does not finish within `seconds` is a deadlock: the
// test program stops with a message instead of hanging (a stuck thread cannot be joined).
template <class F>
auto with_watchdog(F&& f, int seconds = 20) {
  using R = decltype(f());
  std::packaged_task<R()> job(std::forward<F>(f));
  auto result = job.get_future();
  std::thread worker(std::move(job));
  if (result.wait_for(std::chrono::seconds(seconds)) == std::future_status::timeout) {
    std::fprintf(stderr, "FATAL: scheduler did not finish within %d s (deadlock?)\n", seconds);
    std::fflush(stderr);
    std::_Exit(1);
  }
  worker.join();
  return result.get();
}

void spin_ns(std::int64_t ns) {
  const auto end = std::chrono::steady_clock::now() + std::chrono::nanoseconds(ns);
  while (std::chrono::steady_clock::now() < end) {
  }
}

// A random acyclic graph: edges go from lower to higher rank in a random permutation (so ids
// are not a topological order), each task writes 0 to 3 of `resources` resources.
struct RandomGraph {
  int tasks = 0;
  int resources = 0;
  std::vector<std::pair<TaskId, TaskId>> edges;
  std::vector<std::vector<ResourceId>> writes;
  std::vector<int> spin;  // ns of work per task
};

RandomGraph random_graph(unsigned seed, int tasks, int resources, int max_deps, bool insertion_order) {
  std::mt19937 rng(seed);
  RandomGraph g;
  g.tasks = tasks;
  g.resources = resources;
  std::vector<TaskId> order(static_cast<std::size_t>(tasks));  // order[rank] = task
  std::iota(order.begin(), order.end(), 0);
  if (!insertion_order) std::shuffle(order.begin(), order.end(), rng);
  g.writes.resize(static_cast<std::size_t>(tasks));
  g.spin.resize(static_cast<std::size_t>(tasks));
  for (int rank = 0; rank < tasks; ++rank) {
    const TaskId t = order[static_cast<std::size_t>(rank)];
    const int deps = rank == 0 ? 0 : static_cast<int>(rng() % static_cast<unsigned>(max_deps + 1));
    for (int d = 0; d < deps; ++d) {
      // mostly recent tasks, so the graph has long paths as well as width
      const int back = 1 + static_cast<int>(rng() % static_cast<unsigned>(std::min(rank, 64)));
      g.edges.emplace_back(order[static_cast<std::size_t>(rank - back)], t);
    }
    const int nw = resources > 0 ? static_cast<int>(rng() % 4) : 0;
    for (int w = 0; w < nw; ++w)
      g.writes[static_cast<std::size_t>(t)].push_back(static_cast<ResourceId>(rng() % resources));
    g.spin[static_cast<std::size_t>(t)] = static_cast<int>(rng() % 2000);
  }
  return g;
}

// What the tasks of a checked run saw: a global sequence number at entry and exit, and
// whether a resource was in use by another task at entry.
struct Observation {
  std::vector<std::int64_t> start_seq, end_seq, runs, thread;
  std::int64_t overlaps = 0;
  ScheduleStats stats;
  std::vector<TaskRecord> records;
};

Observation run_checked(const RandomGraph& rg, int threads, bool deterministic, bool with_spin = true) {
  TaskRegistry types;
  const auto n = static_cast<std::size_t>(rg.tasks);
  std::vector<std::atomic<std::int64_t>> start(n), end(n), runs(n), thread(n);
  std::vector<std::atomic<int>> in_use(static_cast<std::size_t>(std::max(rg.resources, 1)));
  std::atomic<std::int64_t> seq{0}, overlaps{0};
  std::vector<std::vector<ResourceId>> distinct = rg.writes;
  for (auto& w : distinct) {
    std::sort(w.begin(), w.end());
    w.erase(std::unique(w.begin(), w.end()), w.end());
  }
  auto body = [&](const Task& task, int th) {
    const auto t = task.payload;
    runs[t].fetch_add(1);
    thread[t].store(th);
    start[t].store(seq.fetch_add(1));
    for (auto r : distinct[t])
      if (in_use[static_cast<std::size_t>(r)].fetch_add(1) != 0) overlaps.fetch_add(1);
    if (with_spin) spin_ns(rg.spin[t]);
    for (auto r : distinct[t]) in_use[static_cast<std::size_t>(r)].fetch_sub(1);
    end[t].store(seq.fetch_add(1));
  };
  const auto work = types.register_type("work", body);
  TaskGraph graph(types);
  graph.reserve(n, rg.edges.size());
  for (std::size_t t = 0; t < n; ++t) {
    graph.add_task(work, static_cast<std::int32_t>(t % 97), -1, t, 1 + rg.spin[t]);
    // a task may name the same resource twice: the scheduler must not lock it twice
    for (auto r : rg.writes[t]) graph.add_write(static_cast<TaskId>(t), r);
  }
  for (const auto& [a, b] : rg.edges) graph.add_dependency(a, b);
  Scheduler scheduler(threads);
  with_watchdog([&] {
    scheduler.run(graph, {.deterministic = deterministic, .record = true});
    return 0;
  });
  Observation o;
  for (std::size_t t = 0; t < n; ++t) {
    o.start_seq.push_back(start[t]);
    o.end_seq.push_back(end[t]);
    o.runs.push_back(runs[t]);
    o.thread.push_back(thread[t]);
  }
  o.overlaps = overlaps;
  o.stats = scheduler.stats();
  o.records.assign(scheduler.records().begin(), scheduler.records().end());
  return o;
}

// Checks everything a run must satisfy; returns a description of the first violation.
std::string violation(const RandomGraph& rg, const Observation& o, int threads) {
  for (int t = 0; t < rg.tasks; ++t)
    if (o.runs[t] != 1) return "task " + std::to_string(t) + " ran " + std::to_string(o.runs[t]) + " times";
  for (const auto& [a, b] : rg.edges) {
    if (!(o.end_seq[a] < o.start_seq[b]))
      return "dependency " + std::to_string(a) + " -> " + std::to_string(b) + " violated (sequence)";
    if (!(o.records[a].end_ns <= o.records[b].start_ns))
      return "dependency " + std::to_string(a) + " -> " + std::to_string(b) + " violated (steady_clock)";
  }
  if (o.overlaps != 0) return std::to_string(o.overlaps) + " entries into a resource in use";
  // Intervals of the writers of each resource must be disjoint, in sequence numbers and in
  // the scheduler's steady_clock records.
  using Intervals = std::vector<std::vector<std::pair<std::int64_t, std::int64_t>>>;
  Intervals by_seq(static_cast<std::size_t>(rg.resources)), by_clock(static_cast<std::size_t>(rg.resources));
  for (int t = 0; t < rg.tasks; ++t) {
    auto w = rg.writes[t];
    std::sort(w.begin(), w.end());
    w.erase(std::unique(w.begin(), w.end()), w.end());
    for (auto r : w) {
      by_seq[r].emplace_back(o.start_seq[t], o.end_seq[t]);
      by_clock[r].emplace_back(o.records[t].start_ns, o.records[t].end_ns);
    }
  }
  for (auto* intervals : {&by_seq, &by_clock})
    for (auto& iv : *intervals) {
      std::sort(iv.begin(), iv.end());
      for (std::size_t k = 1; k < iv.size(); ++k)
        if (iv[k].first < iv[k - 1].second)
          return std::string("two writers of a resource overlapped (") +
                 (intervals == &by_seq ? "sequence" : "steady_clock") + ")";
    }
  for (int t = 0; t < rg.tasks; ++t) {
    const auto& r = o.records[t];
    if (r.thread < 0 || r.thread >= threads || r.thread != o.thread[t])
      return "record of task " + std::to_string(t) + ": bad thread";
    if (r.start_ns > r.end_ns || r.start_ns < 0) return "record of task " + std::to_string(t) + ": bad times";
  }
  if (o.stats.tasks != static_cast<std::size_t>(rg.tasks) || o.stats.threads != threads) return "bad stats";
  return "";
}

}  // namespace

BOOST_AUTO_TEST_CASE(registry_names_are_unique_and_found) {
  TaskRegistry types;
  const auto a = types.register_type("density");
  const auto b = types.register_type("force", [](const Task&, int) {});
  BOOST_TEST(a == 0);
  BOOST_TEST(b == 1);
  BOOST_TEST(types.size() == 2u);
  BOOST_TEST(types.name(b) == "force");
  BOOST_TEST(types.find("density").value() == a);
  BOOST_TEST(!types.find("ghost").has_value());
  BOOST_CHECK_THROW(types.register_type("density"), std::invalid_argument);
  BOOST_CHECK_THROW(types.register_type(""), std::invalid_argument);
  BOOST_CHECK_THROW(types.register_type("a,b"), std::invalid_argument);
  BOOST_CHECK_THROW(Scheduler(0), std::invalid_argument);
}

BOOST_AUTO_TEST_CASE(graph_rejects_bad_ids_and_cycles) {
  TaskRegistry types;
  const auto k = types.register_type("kick", [](const Task&, int) {});
  TaskGraph graph(types);
  BOOST_CHECK_THROW(graph.add_task(7), std::out_of_range);
  const auto a = graph.add_task(k, 1);
  const auto b = graph.add_task(k, 2);
  const auto c = graph.add_task(k, 3);
  BOOST_CHECK_THROW(graph.add_dependency(a, 9), std::out_of_range);
  BOOST_CHECK_THROW(graph.add_write(a, -1), std::invalid_argument);
  graph.add_dependency(a, b);
  graph.add_dependency(b, c);
  graph.add_dependency(c, b);
  try {
    graph.finalize(false);
    BOOST_FAIL("cycle not detected");
  } catch (const std::logic_error& e) {
    const std::string msg = e.what();
    BOOST_TEST(msg.find("dependency cycle") != std::string::npos, msg);
    BOOST_TEST(msg.find("task 1 (kick, cell 2)") != std::string::npos, msg);
  }
}

BOOST_AUTO_TEST_CASE(critical_path_priorities) {
  TaskRegistry types;
  const auto k = types.register_type("t", [](const Task&, int) {});
  TaskGraph graph(types);
  // a(1) -> b(2) -> d(4); a -> c(10) -> d; e(3) alone
  const auto a = graph.add_task(k, -1, -1, 0, 1);
  const auto b = graph.add_task(k, -1, -1, 0, 2);
  const auto c = graph.add_task(k, -1, -1, 0, 10);
  const auto d = graph.add_task(k, -1, -1, 0, 4);
  const auto e = graph.add_task(k, -1, -1, 0, 3);
  graph.add_dependency(a, b);
  graph.add_dependency(a, c);
  graph.add_dependency(b, d);
  graph.add_dependency(c, d);
  graph.finalize(false);
  BOOST_TEST(graph.priority(d) == 4);
  BOOST_TEST(graph.priority(c) == 14);
  BOOST_TEST(graph.priority(b) == 6);
  BOOST_TEST(graph.priority(a) == 15);
  BOOST_TEST(graph.priority(e) == 3);
  BOOST_TEST(graph.wait_count(d) == 2);
  graph.set_weight(e, 20);
  graph.finalize(false);  // weights changed: priorities only
  BOOST_TEST(graph.priority(e) == 20);
}

BOOST_AUTO_TEST_CASE(one_thread_runs_heaviest_ready_task_first) {
  TaskRegistry types;
  std::vector<int> order;
  const auto k =
      types.register_type("t", [&](const Task& t, int) { order.push_back(static_cast<int>(t.payload)); });
  TaskGraph graph(types);
  const double weights[] = {3, 9, 1, 7, 5};
  for (int i = 0; i < 5; ++i) graph.add_task(k, -1, -1, static_cast<std::uint64_t>(i), weights[i]);
  Scheduler scheduler(1);
  scheduler.run(graph);
  BOOST_TEST(order == (std::vector<int>{1, 3, 4, 0, 2}), boost::test_tools::per_element());
}

BOOST_AUTO_TEST_CASE(every_task_runs_once_dependencies_and_conflicts_respected) {
  for (bool insertion_order : {true, false})
    for (unsigned seed : {1u, 2u}) {
      const auto rg = random_graph(seed, 800, 16, 3, insertion_order);
      for (int threads : kThreadCounts)
        for (bool det : {false, true}) {
          const auto o = run_checked(rg, threads, det);
          const auto v = violation(rg, o, threads);
          BOOST_TEST(v.empty(),
                     "seed " << seed << " threads " << threads << " deterministic " << det << ": " << v);
        }
    }
}

BOOST_AUTO_TEST_CASE(no_deadlock_on_random_graphs_with_many_conflicts) {
  // Thousands of short tasks, few resources (nearly every ready task conflicts with a running
  // one), many dependencies; the watchdog in run_checked turns a deadlock into a failure.
  for (unsigned seed : {11u, 12u, 13u}) {
    const auto rg = random_graph(seed, 4000, 5 + static_cast<int>(seed % 3) * 20, 4, seed % 2 == 0);
    for (int threads : kThreadCounts)
      for (bool det : {false, true}) {
        const auto o = run_checked(rg, threads, det, /*with_spin=*/false);
        const auto v = violation(rg, o, threads);
        BOOST_TEST(v.empty(),
                   "seed " << seed << " threads " << threads << " deterministic " << det << ": " << v);
      }
  }
}

BOOST_AUTO_TEST_CASE(graph_reused_and_rebuilt) {
  TaskRegistry types;
  std::atomic<int> count{0};
  const auto k = types.register_type("t", [&](const Task&, int) { count.fetch_add(1); });
  TaskGraph graph(types);
  Scheduler scheduler(2);
  for (int i = 0; i < 100; ++i) {
    const auto t = graph.add_task(k, i % 10);
    graph.add_write(t, i % 10);
    if (i > 0) graph.add_dependency(t - 1, t);
  }
  scheduler.run(graph);
  scheduler.run(graph);  // unchanged: reused
  BOOST_TEST(count.load() == 200);
  graph.clear();
  BOOST_TEST(graph.empty());
  for (int i = 0; i < 50; ++i) graph.add_task(k);
  scheduler.run(graph, {.deterministic = true});
  BOOST_TEST(count.load() == 250);
  graph.clear();
  scheduler.run(graph);  // empty graph
  BOOST_TEST(count.load() == 250);
}

BOOST_AUTO_TEST_CASE(exception_names_task_type_cells_and_index) {
  for (int threads : kThreadCounts) {
    TaskRegistry types;
    std::atomic<int> ran{0};
    const auto work = types.register_type("density", [&](const Task&, int) { ran.fetch_add(1); });
    const auto bad = types.register_type("explode", [](const Task& t, int) {
      if (t.payload == 1) throw std::runtime_error("boom");
      if (t.payload == 2) throw NumericalError("NaN in density");
    });
    TaskGraph graph(types);
    for (int i = 0; i < 200; ++i) graph.add_task(work, i);
    const auto culprit = graph.add_task(bad, 3, 5, 1);
    const auto after = graph.add_task(work, 4);
    graph.add_dependency(culprit, after);
    Scheduler scheduler(threads);
    std::string msg, type_name;
    TaskId which = -1;
    with_watchdog([&] {
      try {
        scheduler.run(graph);
      } catch (const TaskFailure& f) {
        which = f.task();
        type_name = f.type_name();
        msg = dynamic_cast<const std::exception&>(f).what();
      }
      return 0;
    });
    BOOST_TEST(which == culprit);
    BOOST_TEST(type_name == "explode");
    BOOST_TEST(msg == "task 200 (explode, cells 3 and 5) failed: boom", msg);
    BOOST_TEST(ran.load() <= 200);  // the successor of the failed task never ran

    // The error kind survives (exit codes), and the scheduler runs the next graph normally.
    graph.clear();
    graph.add_task(bad, 8, -1, 2);
    try {
      scheduler.run(graph);
      BOOST_FAIL("no exception");
    } catch (const NumericalError& e) {
      BOOST_TEST(std::string(e.what()) == "task 0 (explode, cell 8) failed: NaN in density");
      BOOST_TEST(static_cast<int>(exit_code_of(e)) == static_cast<int>(ExitCode::numerical));
    }
    graph.clear();
    for (int i = 0; i < 10; ++i) graph.add_task(work);
    ran = 0;
    scheduler.run(graph);
    BOOST_TEST(ran.load() == 10);
  }
  // A type without a function is reported as its task's failure.
  TaskRegistry types;
  const auto nothing = types.register_type("sort");
  TaskGraph graph(types);
  graph.add_task(nothing, 2);
  Scheduler scheduler(1);
  try {
    scheduler.run(graph);
    BOOST_FAIL("no exception");
  } catch (const std::runtime_error& e) {
    BOOST_TEST(std::string(e.what()) == "task 0 (sort, cell 2) failed: task type 'sort' has no function");
  }
}

namespace {

// Tasks that add floating-point values of very different magnitudes into 12 accumulators
// (self tasks into one, pair tasks into two): the sums depend on the order of the additions.
struct Accumulation {
  std::vector<std::vector<double>> values;  // per task
  std::vector<std::pair<int, int>> cells;   // per task, cj = -1 for self tasks
  std::vector<std::pair<TaskId, TaskId>> edges;
};

Accumulation make_accumulation(unsigned seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> mantissa(-1, 1);
  std::uniform_int_distribution<int> exponent(-20, 20), cell(0, 11);
  Accumulation a;
  for (int t = 0; t < 600; ++t) {
    std::vector<double> v(8);
    for (auto& x : v) x = mantissa(rng) * std::ldexp(1.0, 3 * exponent(rng));
    a.values.push_back(v);
    const int ci = cell(rng), cj = (t % 3 == 0) ? -1 : cell(rng);
    a.cells.emplace_back(ci, cj == ci ? -1 : cj);
    if (t >= 12 && t % 5 == 0) a.edges.emplace_back(t - 12, t);
  }
  return a;
}

void accumulate(const Accumulation& a, std::size_t t, std::vector<double>& acc) {
  for (double x : a.values[t]) {
    acc[static_cast<std::size_t>(a.cells[t].first)] += x;
    if (a.cells[t].second >= 0) acc[static_cast<std::size_t>(a.cells[t].second)] -= 0.5 * x;
  }
}

std::vector<double> run_accumulation(const Accumulation& a, int threads, bool deterministic) {
  std::vector<double> acc(12, 0.0);
  TaskRegistry types;
  const auto sum = types.register_type("sum", [&](const Task& task, int) {
    spin_ns(static_cast<std::int64_t>(task.payload % 7) * 300);  // vary the timing
    accumulate(a, task.payload, acc);
  });
  TaskGraph graph(types);
  for (std::size_t t = 0; t < a.values.size(); ++t) {
    const auto [ci, cj] = a.cells[t];
    const auto id = graph.add_task(sum, ci, cj, t);
    graph.add_write(id, ci);
    if (cj >= 0) graph.add_write(id, cj);
  }
  for (const auto& [x, y] : a.edges) graph.add_dependency(x, y);
  Scheduler scheduler(threads);
  with_watchdog([&] {
    scheduler.run(graph, {.deterministic = deterministic});
    return 0;
  });
  return acc;
}

bool bitwise_equal(const std::vector<double>& x, const std::vector<double>& y) {
  return x.size() == y.size() && std::memcmp(x.data(), y.data(), x.size() * sizeof(double)) == 0;
}

}  // namespace

BOOST_AUTO_TEST_CASE(deterministic_mode_gives_bitwise_identical_sums_for_any_thread_count) {
  const auto a = make_accumulation(42);
  // Insertion order is topological here, so deterministic mode must reproduce the plain
  // serial loop over the tasks.
  std::vector<double> serial(12, 0.0);
  for (std::size_t t = 0; t < a.values.size(); ++t) accumulate(a, t, serial);
  for (int threads : kThreadCounts)
    for (int rep = 0; rep < 4; ++rep)
      BOOST_TEST(bitwise_equal(run_accumulation(a, threads, true), serial),
                 "threads " << threads << " rep " << rep);

  // Without deterministic mode, conflicting writers still never overlap but run in any
  // order, so the sums may differ in the last bits from run to run: reported, not asserted.
  int differing = 0;
  for (int rep = 0; rep < 4; ++rep) differing += bitwise_equal(run_accumulation(a, 4, false), serial) ? 0 : 1;
  BOOST_TEST_MESSAGE("non-deterministic mode, 4 threads: " << differing
                                                           << " of 4 runs differ from the serial sums");
}

BOOST_AUTO_TEST_CASE(deterministic_chains_follow_dependencies_not_only_insertion) {
  // Task 1 must run before task 0 (dependency against insertion order) and both write r0:
  // the chain must follow the dependency, not create a cycle.
  TaskRegistry types;
  std::vector<int> order;
  const auto k =
      types.register_type("t", [&](const Task& t, int) { order.push_back(static_cast<int>(t.payload)); });
  TaskGraph graph(types);
  for (int i = 0; i < 4; ++i) graph.add_write(graph.add_task(k, -1, -1, static_cast<std::uint64_t>(i)), 0);
  graph.add_dependency(1, 0);
  Scheduler scheduler(2);
  scheduler.run(graph, {.deterministic = true});
  BOOST_TEST(order == (std::vector<int>{1, 0, 2, 3}), boost::test_tools::per_element());
  BOOST_TEST(graph.edge_count() == 4u);  // 1->0 and the chain 1->0->2->3
}

BOOST_AUTO_TEST_CASE(asynchronous_task_completes_when_its_poll_says_so) {
  for (int threads : kThreadCounts) {
    TaskRegistry types;
    std::atomic<int> polls{0}, launched{0}, in_flight{0}, overlapped{0};
    std::atomic<bool> done_seen{false}, successor_early{false};
    const auto gpu = types.register_type(
        "gpu_batch",
        [&](const Task&, int) {
          launched.fetch_add(1);
          in_flight.store(1);
        },
        [&](const Task&, int) {
          if (polls.fetch_add(1) < 5) return false;
          in_flight.store(0);
          done_seen = true;
          return true;
        });
    const auto cpu = types.register_type("cpu", [&](const Task& t, int) {
      if (t.payload == 1 && !done_seen) successor_early = true;   // successor of the batch
      if (t.payload == 2 && in_flight.load()) overlapped = true;  // writes the batch's cell
    });
    TaskGraph graph(types);
    const auto batch = graph.add_task(gpu, 0);
    graph.add_write(batch, 0);
    const auto next = graph.add_task(cpu, 1, -1, 1);
    graph.add_dependency(batch, next);
    graph.add_write(graph.add_task(cpu, 0, -1, 2), 0);
    for (int i = 0; i < 20; ++i) graph.add_task(cpu, 2, -1, 3);
    Scheduler scheduler(threads);
    with_watchdog([&] {
      scheduler.run(graph, {.record = true});
      return 0;
    });
    BOOST_TEST(launched.load() == 1);
    BOOST_TEST(polls.load() == 6);
    BOOST_TEST(!successor_early.load());
    BOOST_TEST(!overlapped.load());
    BOOST_TEST(scheduler.records()[batch].end_ns <= scheduler.records()[next].start_ns);
  }
}

// An asynchronous task's time in flight is waiting, not work: the busy time counts its
// function and the poll that found it done only. (Under MPI the busy time per rank decides a
// repartition: a rank whose receive task waited for a slower rank's message looked as busy as
// that rank, and the imbalance went unseen.) The batch here is in flight while another task
// sleeps 30 ms, so counted whole it would add at least 30 ms to the busy time; its own calls
// take microseconds, so half of its span is a bound that only a counted wait exceeds.
BOOST_AUTO_TEST_CASE(an_asynchronous_tasks_time_in_flight_is_not_busy_time) {
  for (int threads : kThreadCounts) {
    TaskRegistry types;
    std::atomic<bool> launched{false}, released{false};
    const auto batch_type = types.register_type(
        "in_flight", [&](const Task&, int) { launched = true; }, [&](const Task&, int) { return released.load(); });
    const auto work_type = types.register_type("work", [&](const Task&, int) {
      while (!launched) std::this_thread::yield();  // another thread launches it (one thread: first, by weight)
      std::this_thread::sleep_for(std::chrono::milliseconds(30));
      released = true;
    });
    TaskGraph graph(types);
    const auto batch = graph.add_task(batch_type, 0, -1, 0, 1e6);
    const auto work = graph.add_task(work_type, 1, -1, 0, 1);
    Scheduler scheduler(threads);
    with_watchdog([&] {
      scheduler.run(graph, {.record = true});
      return 0;
    });
    const auto& r = scheduler.records();
    const std::int64_t span = r[batch].end_ns - r[batch].start_ns, worked = r[work].end_ns - r[work].start_ns;
    BOOST_TEST(span >= 30'000'000, threads << " threads");
    BOOST_TEST(scheduler.stats().busy_ns - worked < span / 2, threads << " threads: busy " << scheduler.stats().busy_ns
                                                                  << " ns, the work " << worked << " ns, in flight "
                                                                  << span << " ns");
  }
}

BOOST_AUTO_TEST_CASE(after_task_check_runs_once_per_task_while_it_holds_its_resources) {
  // The check of a task runs once, after the task's function (for an asynchronous task, after
  // its poll said done), before any task it unlocks and while no other writer of its resources
  // runs; an exception from it fails the task as one from the task itself.
  for (int threads : kThreadCounts) {
    TaskRegistry types;
    constexpr int kTasks = 400, kResources = 6;
    std::vector<std::atomic<int>> ran(kTasks), checked(kTasks);
    std::array<std::atomic<int>, kResources> writing{};
    std::atomic<int> bad{0};
    const auto work = types.register_type("work", [&](const Task& t, int) {
      if (writing[t.ci].fetch_add(1) != 0) ++bad;  // another writer of the resource is running
      ran[t.payload].fetch_add(1);
      spin_ns(static_cast<std::int64_t>(t.payload % 5) * 200);
    });
    std::atomic<int> polls{0};
    const auto async = types.register_type(
        "async", [&](const Task& t, int) { writing[t.ci].fetch_add(1), ran[t.payload].fetch_add(1); },
        [&](const Task&, int) { return polls.fetch_add(1) >= 3; });
    TaskGraph graph(types);
    for (int i = 0; i < kTasks; ++i) {
      const auto t = graph.add_task(i == 7 ? async : work, i % kResources, -1, std::uint64_t(i));
      graph.add_write(t, i % kResources);
      if (i >= 10 && i % 3 == 0) graph.add_dependency(t - 10, t);
    }
    ScheduleOptions options;
    options.after_task = [&](TaskId id, const Task& t) {
      if (ran[t.payload].load() != 1 || checked[t.payload].fetch_add(1) != 0) ++bad;
      if (t.payload != std::uint64_t(id)) ++bad;
      for (auto s : graph.successors(id))
        if (ran[graph.task(s).payload].load() != 0) ++bad;  // a task it unlocks already started
      if (writing[t.ci].fetch_sub(1) != 1) ++bad;
    };
    Scheduler scheduler(threads);
    with_watchdog([&] {
      scheduler.run(graph, options);
      return 0;
    });
    int once = 0;
    for (int i = 0; i < kTasks; ++i) once += ran[i].load() == 1 && checked[i].load() == 1;
    BOOST_TEST(once == kTasks, "threads " << threads);
    BOOST_TEST(bad.load() == 0, "threads " << threads);

    // A check that throws fails its task: the error names the task and keeps its kind; the
    // tasks the failed one unlocks never start. Then a run without a check calls nothing.
    graph.clear();
    for (auto& r : ran) r = 0;
    for (auto& w : writing) w = 0;
    const auto first = graph.add_task(work, 2, -1, 0);
    graph.add_dependency(first, graph.add_task(work, 3, -1, 1));
    options.after_task = [](TaskId, const Task& t) {
      if (t.payload == 0) throw NumericalError("non-finite Density");
    };
    try {
      scheduler.run(graph, options);
      BOOST_FAIL("no exception");
    } catch (const NumericalError& e) {
      BOOST_TEST(std::string(e.what()) == "task 0 (work, cell 2) failed: non-finite Density");
      const auto* failure = dynamic_cast<const TaskFailure*>(&e);
      BOOST_TEST_REQUIRE(failure != nullptr);
      BOOST_TEST(failure->type_name() == "work");
    }
    BOOST_TEST(ran[1].load() == 0);
    for (auto& w : writing) w = 0;
    scheduler.run(graph);
    BOOST_TEST(ran[1].load() == 1);
  }
}

BOOST_AUTO_TEST_CASE(records_stats_and_measured_weights) {
  TaskRegistry types;
  const auto k =
      types.register_type("work", [](const Task& t, int) { spin_ns(static_cast<std::int64_t>(t.payload)); });
  TaskGraph graph(types);
  for (int i = 0; i < 40; ++i) graph.add_task(k, i, -1, 20000 + 1000 * static_cast<std::uint64_t>(i % 4));
  Scheduler scheduler(2);
  scheduler.run(graph);
  BOOST_TEST(scheduler.records().empty());  // not recorded
  scheduler.run(graph, {.record = true});
  const auto rec = scheduler.records();
  BOOST_REQUIRE(rec.size() == 40u);
  const auto& st = scheduler.stats();
  BOOST_TEST(st.wall_ns > 0);
  BOOST_TEST(st.busy_ns >= 40 * 20000);
  BOOST_TEST(st.busy_fraction() > 0.0);
  BOOST_TEST(st.busy_fraction() <= 1.0);
  BOOST_TEST(busy_fraction(rec, 2, st.wall_ns) == st.busy_fraction(), boost::test_tools::tolerance(1e-12));
  for (const auto& r : rec) BOOST_TEST(r.end_ns <= st.wall_ns);
  use_measured_weights(graph, rec);
  BOOST_TEST(graph.task(7).weight == static_cast<double>(rec[7].end_ns - rec[7].start_ns));
  BOOST_TEST(graph.task(7).weight >= 23000);
  BOOST_CHECK_THROW(use_measured_weights(graph, rec.first(3)), std::invalid_argument);
}

BOOST_AUTO_TEST_CASE(each_thread_starts_in_its_block_of_cells) {
  // Cells 0..89 of weight 1 and 90..119 of weight 3, inserted in a shuffled order: three
  // threads' blocks of equal weight (60) are cells [0, 60), [60, 100) and [100, 120). A thread
  // takes from its own queue first, so its first task lies in its block, unless the others
  // had already taken every task of that block (they steal only from a queue not their own):
  // then each of the two others may hold one it took but had not started yet, no more.
  TaskRegistry types;
  const auto k =
      types.register_type("work", [](const Task& t, int) { spin_ns(static_cast<std::int64_t>(t.payload)); });
  std::vector<int> cells(120);
  for (int c = 0; c < 120; ++c) cells[std::size_t(c)] = c;
  std::mt19937 rng(5);
  std::shuffle(cells.begin(), cells.end(), rng);
  TaskGraph graph(types);
  for (int c : cells) graph.add_task(k, c, -1, 50000, c < 90 ? 1.0 : 3.0);
  auto block_of = [](int c) { return c < 60 ? 0 : c < 100 ? 1 : 2; };
  Scheduler scheduler(3);
  for (int round = 0; round < 3; ++round) {
    scheduler.run(graph, {.record = true});
    const auto rec = scheduler.records();
    BOOST_REQUIRE(rec.size() == 120u);
    for (int q = 0; q < 3; ++q) {
      const TaskRecord* first = nullptr;
      for (const auto& r : rec)
        if (r.thread == q && (!first || r.start_ns < first->start_ns)) first = &r;
      if (!first || block_of(first->ci) == q) continue;
      int waited = 0;
      for (const auto& r : rec) waited += block_of(r.ci) == q && r.start_ns >= first->start_ns;
      BOOST_TEST(waited <= 2, "thread " << q << " began with cell " << first->ci << " while " << waited
                                        << " cells of its block waited");
    }
  }
}

BOOST_AUTO_TEST_CASE(for_each_runs_every_piece_once_and_keeps_the_last_runs_records) {
  // The passes outside the graph (the rebuild, the leaves' measures) run as for_each pieces:
  // each exactly once, on a thread index in range, without touching what the engine reads of
  // the graph it ran before (its records and statistics).
  TaskRegistry types;
  const auto k = types.register_type("work", [](const Task&, int) { spin_ns(2000); });
  TaskGraph graph(types);
  for (int i = 0; i < 10; ++i) graph.add_task(k, i);
  for (int threads : kThreadCounts) {
    Scheduler scheduler(threads);
    scheduler.run(graph, {.record = true});
    const auto wall = scheduler.stats().wall_ns;
    const std::vector<TaskRecord> before(scheduler.records().begin(), scheduler.records().end());
    for (std::size_t n : {0, 1, 7, 1000}) {
      std::vector<std::atomic<int>> runs(n);
      std::atomic<int> bad_thread{0};
      scheduler.for_each(n, [&](std::size_t i, int thread) {
        runs[i].fetch_add(1);
        if (thread < 0 || thread >= threads) bad_thread.fetch_add(1);
      });
      BOOST_TEST(std::all_of(runs.begin(), runs.end(), [](const auto& r) { return r.load() == 1; }));
      BOOST_TEST(bad_thread.load() == 0);
    }
    BOOST_TEST(scheduler.stats().wall_ns == wall);
    BOOST_REQUIRE(scheduler.records().size() == before.size());
    for (std::size_t t = 0; t < before.size(); ++t) BOOST_TEST(scheduler.records()[t].end_ns == before[t].end_ns);
    // Through the ParallelFor handed to the lower layers: the same, in blocks covering the range once.
    const ParallelFor parallel = scheduler.parallel_for();
    BOOST_TEST(parallel.workers == threads);
    std::vector<int> covered(12345, 0);
    parallel.blocks(covered.size(), 100, [&](std::size_t first, std::size_t last, int) {
      for (std::size_t i = first; i < last; ++i) ++covered[i];
    });
    BOOST_TEST(std::all_of(covered.begin(), covered.end(), [](int c) { return c == 1; }));
    // A piece's exception comes back to the caller; the pool runs the next call as usual.
    BOOST_CHECK_THROW(scheduler.for_each(50,
                                         [](std::size_t i, int) {
                                           if (i == 17) throw std::runtime_error("piece 17");
                                         }),
                      std::runtime_error);
    std::atomic<int> after{0};
    scheduler.for_each(20, [&](std::size_t, int) { after.fetch_add(1); });
    BOOST_TEST(after.load() == 20);
  }
  // Not from inside a task (run is not reentrant): refused, not deadlocked.
  Scheduler scheduler(2);
  std::atomic<int> refused{0};
  TaskRegistry inner;
  const auto t = inner.register_type("nested", [&](const Task&, int) {
    try {
      scheduler.for_each(4, [](std::size_t, int) {});
    } catch (const std::logic_error&) {
      refused.fetch_add(1);
    }
  });
  TaskGraph g(inner);
  for (int i = 0; i < 3; ++i) g.add_task(t, i);
  with_watchdog([&] { scheduler.run(g); });
  BOOST_TEST(refused.load() == 3);
}

BOOST_AUTO_TEST_CASE(csv_writer_expected_lines) {
  TaskRegistry types;
  const auto density = types.register_type("density");
  const auto pair = types.register_type("density_pair");
  const std::vector<TaskRecord> rec = {{density, 4, -1, 0, 10, 250}, {pair, 4, 7, 1, 12, 900}};
  std::ostringstream out;
  write_task_csv(out, types, rec);
  BOOST_TEST(out.str() ==
             "type,cell_i,cell_j,thread,start_ns,end_ns\n"
             "density,4,-1,0,10,250\n"
             "density_pair,4,7,1,12,900\n");
  BOOST_TEST(task_csv_name(12) == "tasks_12.csv");
  const auto dir = testing::scratch_dir("engine_csv");
  write_task_csv(dir / task_csv_name(3), types, rec);
  std::ifstream in(dir / "tasks_3.csv");
  std::stringstream text;
  text << in.rdbuf();
  BOOST_TEST(text.str() == out.str());
}

BOOST_AUTO_TEST_CASE(dot_writer_expected_lines) {
  TaskRegistry types;
  const auto density = types.register_type("density");
  const auto pair = types.register_type("pair");
  const auto ghost = types.register_type("ghost");
  const auto drift = types.register_type("drift");
  TaskGraph graph(types);
  const auto d0 = graph.add_task(density, 0);
  const auto p01 = graph.add_task(pair, 0, 1);
  const auto g0 = graph.add_task(ghost, 0);
  graph.add_task(drift);
  graph.add_dependency(d0, g0);
  graph.add_dependency(p01, g0);
  graph.add_write(d0, 0);
  graph.add_write(p01, 0);
  graph.add_write(p01, 1);
  std::ostringstream out;
  write_dot(out, graph);
  BOOST_TEST(out.str() ==
             "digraph tasks {\n"
             "  node [shape=box];\n"
             "  t0 [label=\"density\\n0\"];\n"
             "  t1 [label=\"pair\\n0,1\"];\n"
             "  t2 [label=\"ghost\\n0\"];\n"
             "  t3 [label=\"drift\"];\n"
             "  t0 -> t2;\n"
             "  t1 -> t2;\n"
             "  t0 -> t1 [style=dashed, dir=none, color=red, label=\"r0\"];\n"
             "}\n");
}
