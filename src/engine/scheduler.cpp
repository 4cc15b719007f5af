#include "engine/scheduler.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstring>
#include <limits>
#include <mutex>
#include <sstream>
#include <stdexcept>
#include <thread>
#include <vector>

#include "base/error.h"
#include "io/atomic_file.h"

namespace banyan::engine {

namespace {

using Clock = std::chrono::steady_clock;

inline void cpu_relax() {
#if defined(__x86_64__) || defined(__i386__)
  __builtin_ia32_pause();
#elif defined(__aarch64__)
  asm volatile("yield");
#endif
}

// Test-and-test-and-set lock for the ready queues (held for a few hundred nanoseconds).
class SpinLock {
 public:
  void lock() {
    for (int spins = 0; flag_.exchange(true, std::memory_order_acquire);) {
      while (flag_.load(std::memory_order_relaxed)) {
        if (++spins < 64)
          cpu_relax();
        else
          std::this_thread::yield();  // the holder may have been descheduled
      }
    }
  }
  bool try_lock() {
    return !flag_.load(std::memory_order_relaxed) && !flag_.exchange(true, std::memory_order_acquire);
  }
  void unlock() { flag_.store(false, std::memory_order_release); }

 private:
  std::atomic<bool> flag_{false};
};

// A ready task as one integer: its priority as float bits (monotonic for priorities >= 0) in
// the high half, the complement of its id in the low half (equal priorities: smaller id first).
// One integer compare per heap step, and 8 bytes per entry.
using Ready = std::uint64_t;
inline Ready ready_key(double priority, TaskId id) {
  const float p = priority > 0 ? static_cast<float>(priority) : 0.0f;
  std::uint32_t bits;
  std::memcpy(&bits, &p, sizeof bits);
  return (static_cast<std::uint64_t>(bits) << 32) | (0xffffffffu - static_cast<std::uint32_t>(id));
}
inline TaskId ready_id(Ready r) { return static_cast<TaskId>(0xffffffffu - static_cast<std::uint32_t>(r)); }

// A thread's ready tasks: a binary max-heap in an array, scanned in array order (roughly best
// first) for a task whose resources are free.
struct alignas(64) ReadyQueue {
  SpinLock lock;
  std::atomic<std::int32_t> size{0};  // heap.size(), readable without the lock
  std::vector<Ready> heap;
};

// Counters a thread keeps to itself (summed into ScheduleStats at the end of a run).
struct alignas(64) ThreadState {
  std::vector<TaskId> unlocked;  // scratch: tasks a finished task made ready
  std::vector<TaskId> routed;    // scratch: those of them going to one queue
  TaskId next = -1;              // continuation: unlocked here, resources locked, runs next
  std::int64_t done = 0;         // finished tasks not yet subtracted from `remaining`
  std::int64_t busy_ns = 0;
  std::uint64_t steals = 0;
  std::uint64_t lock_failures = 0;
};

constexpr int kSpins = 12;   // idle rounds with 2^round pauses (capped) before yielding
constexpr int kYields = 16;  // idle rounds with a yield before sleeping
// Between runs a worker (and, at the end of a run, the caller waiting for the workers) looks
// for the next run this long before sleeping: a step runs several graphs and passes with a
// little serial work between them, and a sleep's wake-up (a futex round trip each way, ~40 us
// a run on a virtual machine) would cost more than the work of a small step's graphs. It
// yields while looking, so a core shared with other processes is given up.
constexpr auto kLinger = std::chrono::microseconds(500);

}  // namespace

double ScheduleStats::busy_fraction() const {
  return threads > 0 && wall_ns > 0 ? static_cast<double>(busy_ns) / (static_cast<double>(threads) * wall_ns)
                                    : 0;
}

struct Scheduler::Impl {
  explicit Impl(int n) : nthreads(n), queues(new ReadyQueue[n]), state(new ThreadState[n]) {}

  // ---- the graph being run
  const TaskGraph* graph = nullptr;
  const Task* tasks = nullptr;
  const TaskRegistry* types = nullptr;
  const TaskCheck* after_task = nullptr;  // null when the run has none
  bool record = false;
  bool use_locks = false;

  // ---- per-run state, capacity kept between runs
  int nthreads;
  std::unique_ptr<ReadyQueue[]> queues;
  std::unique_ptr<ThreadState[]> state;
  std::unique_ptr<std::atomic<std::int32_t>[]> wait;
  std::size_t wait_capacity = 0;
  std::unique_ptr<std::atomic<std::uint8_t>[]> locks;
  std::size_t lock_capacity = 0;
  std::vector<TaskRecord> records;
  std::vector<double> cell_weight;     // scratch of prepare(), zero between runs
  std::vector<std::int32_t> touched;   // scratch of prepare(): the cells with tasks
  std::vector<TaskId> cell_free;       // scratch of prepare()
  // The cells of each thread in this run: thread q owns the cells c with
  // block_start[q] <= c < block_start[q + 1] (see prepare()).
  std::vector<std::int32_t> block_start;
  // The cell a task is placed by: its first, else its second (-1: none).
  static std::int32_t cell_of(const Task& task) { return task.ci >= 0 ? task.ci : task.cj; }
  int owner(TaskId t, int otherwise) const {
    const std::int32_t c = cell_of(tasks[t]);
    if (c < 0 || nthreads == 1) return otherwise;
    return static_cast<int>(std::upper_bound(block_start.begin() + 1, block_start.end() - 1, c) -
                            (block_start.begin() + 1));
  }
  std::size_t records_valid = 0;
  Clock::time_point t0;
  std::atomic<std::int64_t> remaining{0};
  std::atomic<bool> abort{false};
  std::mutex error_mutex;
  std::exception_ptr error;
  ScheduleStats stats;
  bool running = false;

  // ---- for_each: one task type whose tasks run pieces of the body given
  TaskRegistry loop_types;
  TaskGraph loop_graph{loop_types};
  TaskTypeId loop_type = 0;
  const ParallelFor::Body* loop_body = nullptr;
  std::vector<PassRecord>* pass_log = nullptr;

  // ---- asynchronous tasks (those whose type has a poll)
  std::mutex inflight_mutex;
  std::vector<TaskId> inflight;
  std::atomic<std::int32_t> inflight_count{0};

  // ---- sleeping inside a run
  std::atomic<std::int32_t> sleepers{0};
  std::mutex sleep_mutex;
  std::condition_variable sleep_cv;
  std::uint64_t epoch = 0;  // guarded by sleep_mutex

  // ---- the pool between runs
  std::vector<std::thread> workers;
  std::mutex control_mutex;
  std::condition_variable start_cv, done_cv;
  std::atomic<std::uint64_t> generation{0};  // written under control_mutex
  std::atomic<int> active{0};                // workers inside the current run
  std::atomic<bool> stop{false};             // written under control_mutex

  std::int64_t now_ns() const {
    return std::chrono::duration_cast<std::chrono::nanoseconds>(Clock::now() - t0).count();
  }

  // ---- max-heap of Ready keys
  static void sift_up(std::vector<Ready>& h, std::size_t i) {
    const Ready x = h[i];
    while (i > 0) {
      const std::size_t p = (i - 1) / 2;
      if (h[p] >= x) break;
      h[i] = h[p];
      i = p;
    }
    h[i] = x;
  }
  static void sift_down(std::vector<Ready>& h, std::size_t i) {
    const std::size_t n = h.size();
    const Ready x = h[i];
    for (;;) {
      std::size_t child = 2 * i + 1;
      if (child >= n) break;
      if (child + 1 < n && h[child] < h[child + 1]) ++child;
      if (x >= h[child]) break;
      h[i] = h[child];
      i = child;
    }
    h[i] = x;
  }
  static void remove_at(std::vector<Ready>& h, std::size_t i) {
    if (i == 0) {
      // Floyd: move the hole down along the larger children, then sift the last entry up from
      // there (it usually belongs near the bottom): one comparison per level instead of two.
      const std::size_t n = h.size() - 1;
      std::size_t hole = 0;
      for (std::size_t child = 1; child < n; child = 2 * hole + 1) {
        if (child + 1 < n && h[child] < h[child + 1]) ++child;
        h[hole] = h[child];
        hole = child;
      }
      h[hole] = h[n];
      h.pop_back();
      if (hole < h.size()) sift_up(h, hole);
      return;
    }
    h[i] = h.back();
    h.pop_back();
    if (i < h.size()) {
      sift_up(h, i);
      sift_down(h, i);
    }
  }

  // ---- resources
  bool try_lock_resources(TaskId t) {
    if (!use_locks) return true;
    const auto res = graph->resources(t);
    for (std::size_t k = 0; k < res.size(); ++k) {
      auto& l = locks[static_cast<std::size_t>(res[k])];
      if (l.load(std::memory_order_relaxed) != 0 || l.exchange(1, std::memory_order_acquire) != 0) {
        for (std::size_t j = 0; j < k; ++j)
          locks[static_cast<std::size_t>(res[j])].store(0, std::memory_order_release);
        return false;
      }
    }
    return true;
  }
  bool release_resources(TaskId t) {
    if (!use_locks) return false;
    const auto res = graph->resources(t);
    for (auto r : res) locks[static_cast<std::size_t>(r)].store(0, std::memory_order_release);
    return !res.empty();
  }

  // ---- queues
  // The best task of queue q whose resources could be locked (-1 if none).
  TaskId take_from(ReadyQueue& q, ThreadState& me) {
    auto& h = q.heap;
    for (std::size_t i = 0; i < h.size(); ++i) {
      const TaskId t = ready_id(h[i]);
      if (try_lock_resources(t)) {
        remove_at(h, i);
        q.size.store(static_cast<std::int32_t>(h.size()), std::memory_order_relaxed);
        return t;
      }
      ++me.lock_failures;
    }
    return -1;
  }
  // A task for thread `self`: its own queue first, then the others' (try-locked unless
  // `blocking`, which the last check before sleeping uses).
  TaskId acquire(int self, bool blocking) {
    ThreadState& me = state[self];
    for (int k = 0; k < nthreads; ++k) {
      ReadyQueue& q = queues[(self + k) % nthreads];
      if (q.size.load(std::memory_order_relaxed) == 0) continue;
      if (k == 0 || blocking)
        q.lock.lock();
      else if (!q.lock.try_lock())
        continue;
      const TaskId t = take_from(q, me);
      q.lock.unlock();
      if (t >= 0) {
        if (k != 0) ++me.steals;
        return t;
      }
    }
    return -1;
  }
  void push(int self, const std::vector<TaskId>& ready) {
    ReadyQueue& q = queues[self];
    q.lock.lock();
    for (auto t : ready) {
      q.heap.push_back(ready_key(graph->priority(t), t));
      sift_up(q.heap, q.heap.size() - 1);
    }
    q.size.store(static_cast<std::int32_t>(q.heap.size()), std::memory_order_relaxed);
    q.lock.unlock();
  }

  // ---- waking sleepers
  void wake_all() {
    {
      std::lock_guard<std::mutex> g(sleep_mutex);
      ++epoch;
    }
    sleep_cv.notify_all();
  }
  // After publishing work (tasks queued, resources released): wakes sleepers, if any. The
  // fence pairs with the one in sleep(): either the sleeper sees the work or we see it.
  void notify_sleepers() {
    std::atomic_thread_fence(std::memory_order_seq_cst);
    if (sleepers.load(std::memory_order_relaxed) > 0) wake_all();
  }

  // ---- running tasks
  void execute(TaskId t, int self) {
    const Task& task = tasks[t];
    const TaskType& type = types->type(task.type);
    const std::int64_t start = record ? now_ns() : 0;
    try {
      if (!type.run) throw std::logic_error("task type '" + type.name + "' has no function");
      type.run(task, self);
      if (type.poll) {
        if (record) {
          records[t] = TaskRecord{task.type, task.ci, task.cj, self, start, 0};
          state[self].busy_ns += now_ns() - start;
        }
        std::lock_guard<std::mutex> g(inflight_mutex);
        inflight.push_back(t);
        inflight_count.fetch_add(1, std::memory_order_relaxed);
        return;
      }
      if (after_task) (*after_task)(t, task);
    } catch (...) {
      fail(t, std::current_exception());
      release_resources(t);
      return;
    }
    finish(t, self, start, self);
  }
  // Completes task t on thread `self`: releases its resources, queues the tasks it unlocks.
  // `ran_on`: the thread that ran it (differs from self for an asynchronous task). `busy_from`:
  // when the work counted as busy began (an asynchronous task: the poll that found it done;
  // its time in flight is waiting, which would hide a rank's imbalance as work).
  void finish(TaskId t, int self, std::int64_t start, int ran_on, std::int64_t busy_from = -1) {
    ThreadState& me = state[self];
    if (record) {
      const Task& task = tasks[t];
      const std::int64_t end = now_ns();
      records[t] = TaskRecord{task.type, task.ci, task.cj, ran_on, start, end};
      me.busy_ns += end - (busy_from >= 0 ? busy_from : start);
    }
    const bool released = release_resources(t);
    me.unlocked.clear();
    for (auto s : graph->successors(t))
      if (wait[s].fetch_sub(1, std::memory_order_acq_rel) == 1) me.unlocked.push_back(s);
    // The best unlocked task of this thread's block of cells runs next here without going
    // through a queue (chains do not bounce between threads); the others are queued on the
    // thread whose block holds their cell, where idle threads can steal them.
    bool queued = false;
    if (!me.unlocked.empty()) {
      std::size_t best = me.unlocked.size();
      for (std::size_t k = 0; me.next < 0 && k < me.unlocked.size(); ++k)
        if (owner(me.unlocked[k], self) == self &&
            (best == me.unlocked.size() || graph->priority(me.unlocked[k]) > graph->priority(me.unlocked[best])))
          best = k;
      if (best < me.unlocked.size() && try_lock_resources(me.unlocked[best])) {
        me.next = me.unlocked[best];
        me.unlocked[best] = me.unlocked.back();
        me.unlocked.pop_back();
      }
      while (!me.unlocked.empty()) {
        const int q = owner(me.unlocked.back(), self);
        me.routed.clear();
        for (std::size_t k = me.unlocked.size(); k-- > 0;)
          if (owner(me.unlocked[k], self) == q) {
            me.routed.push_back(me.unlocked[k]);
            me.unlocked[k] = me.unlocked.back();
            me.unlocked.pop_back();
          }
        push(q, me.routed);
        queued = true;
      }
    }
    ++me.done;
    if (nthreads > 1 && (released || queued)) notify_sleepers();
  }
  // Polls the asynchronous tasks in flight (one thread at a time); completes those done.
  void poll_inflight(int self) {
    if (inflight_count.load(std::memory_order_relaxed) == 0) return;
    std::unique_lock<std::mutex> g(inflight_mutex, std::try_to_lock);
    if (!g) return;
    for (std::size_t i = 0; i < inflight.size();) {
      const TaskId t = inflight[i];
      const Task& task = tasks[t];
      bool done = false;
      const std::int64_t polled = record ? now_ns() : 0;
      try {
        done = types->type(task.type).poll(task, self);
        if (done && after_task) (*after_task)(t, task);
      } catch (...) {
        fail(t, std::current_exception());
        done = true;
      }
      if (!done) {
        ++i;
        continue;
      }
      inflight[i] = inflight.back();
      inflight.pop_back();
      inflight_count.fetch_sub(1, std::memory_order_relaxed);
      if (abort.load(std::memory_order_relaxed))
        release_resources(t);
      else
        finish(t, self, record ? records[t].start_ns : 0, record ? records[t].thread : self, polled);
    }
  }
  // Subtracts this thread's finished tasks from the global count; true when all are done.
  bool flush_done(int self) {
    ThreadState& me = state[self];
    if (me.done == 0) return remaining.load(std::memory_order_acquire) == 0;
    const std::int64_t left = remaining.fetch_sub(me.done, std::memory_order_acq_rel) - me.done;
    me.done = 0;
    if (left == 0) wake_all();
    return left == 0;
  }
  bool over() const {
    return abort.load(std::memory_order_relaxed) || remaining.load(std::memory_order_acquire) == 0;
  }

  void fail(TaskId t, std::exception_ptr cause) {
    {
      std::lock_guard<std::mutex> g(error_mutex);
      if (!error) error = wrap(t, std::move(cause));
    }
    abort.store(true, std::memory_order_relaxed);
    wake_all();
  }
  std::exception_ptr wrap(TaskId t, std::exception_ptr cause) const {
    const Task& task = tasks[t];
    const std::string& name = types->name(task.type);
    const std::string where =
        "task " + std::to_string(t) + " (" + name + ", " + describe_cells(task.ci, task.cj) + ") failed: ";
    TaskFailure info(t, name, task.ci, task.cj, cause);
    try {
      std::rethrow_exception(cause);
    } catch (const NumericalError& e) {
      return std::make_exception_ptr(TaskErrorOf<NumericalError>(where + e.what(), std::move(info)));
    } catch (const InputError& e) {
      return std::make_exception_ptr(TaskErrorOf<InputError>(where + e.what(), std::move(info)));
    } catch (const std::exception& e) {
      return std::make_exception_ptr(TaskErrorOf<std::runtime_error>(where + e.what(), std::move(info)));
    } catch (...) {
      return std::make_exception_ptr(
          TaskErrorOf<std::runtime_error>(where + "unknown exception", std::move(info)));
    }
  }

  // The loop every thread runs during a run.
  void work(int self) {
    int idle = 0;
    while (!abort.load(std::memory_order_relaxed)) {
      poll_inflight(self);
      ThreadState& me = state[self];
      TaskId t = me.next;
      if (t >= 0)
        me.next = -1;
      else
        t = acquire(self, false);
      if (t >= 0) {
        idle = 0;
        execute(t, self);
        continue;
      }
      if (flush_done(self)) break;
      if (++idle < kSpins) {
        // Exponential back-off: fewer looks at the other queues' cache lines.
        for (int k = 0; k < (1 << idle); ++k) cpu_relax();
        continue;
      }
      if (idle < kSpins + kYields || inflight_count.load(std::memory_order_relaxed) > 0) {
        std::this_thread::yield();  // someone must keep polling while tasks are in flight
        continue;
      }
      // Sleep until someone publishes work; check once more after announcing ourselves.
      sleepers.fetch_add(1, std::memory_order_relaxed);
      std::atomic_thread_fence(std::memory_order_seq_cst);
      std::uint64_t seen;
      {
        std::lock_guard<std::mutex> g(sleep_mutex);
        seen = epoch;
      }
      t = over() ? -1 : acquire(self, true);
      if (t < 0 && !over() && inflight_count.load(std::memory_order_relaxed) == 0) {
        std::unique_lock<std::mutex> g(sleep_mutex);
        sleep_cv.wait(g, [&] { return epoch != seen; });
      }
      sleepers.fetch_sub(1, std::memory_order_relaxed);
      idle = 0;
      if (t >= 0) execute(t, self);
    }
    flush_done(self);
  }

  // Waits until ready() (a look at atomics) holds: looks for kLinger, then sleeps on `cv`.
  template <class Ready>
  void linger_then_wait(std::condition_variable& cv, const Ready& ready) {
    const auto until = Clock::now() + kLinger;
    for (int k = 0; !ready(); ++k) {
      if (k < 64) {
        cpu_relax();
        continue;
      }
      if (Clock::now() >= until) {
        std::unique_lock<std::mutex> g(control_mutex);
        cv.wait(g, ready);
        return;
      }
      std::this_thread::yield();
    }
  }

  void worker_main(int self) {
    std::uint64_t seen = 0;
    for (;;) {
      linger_then_wait(start_cv, [&] {
        return stop.load(std::memory_order_acquire) || generation.load(std::memory_order_acquire) != seen;
      });
      if (stop.load(std::memory_order_acquire)) return;
      seen = generation.load(std::memory_order_acquire);
      work(self);
      if (active.fetch_sub(1, std::memory_order_acq_rel) == 1) {
        // The caller checks `active` under the mutex before it sleeps: no lost wake-up.
        std::lock_guard<std::mutex> g(control_mutex);
        done_cv.notify_one();
      }
    }
  }

  void prepare(const TaskGraph& g, const ScheduleOptions& options) {
    graph = &g;
    tasks = g.tasks().data();
    types = &g.types();
    after_task = options.after_task ? &options.after_task : nullptr;
    record = options.record;
    use_locks = !g.finalized_deterministic() && g.resource_count() > 0;
    const std::size_t n = g.size();
    if (wait_capacity < n) {
      wait_capacity = std::max(n, 2 * wait_capacity);
      wait.reset(new std::atomic<std::int32_t>[wait_capacity]);
    }
    for (std::size_t t = 0; t < n; ++t)
      wait[t].store(g.wait_count(static_cast<TaskId>(t)), std::memory_order_relaxed);
    if (use_locks) {
      if (lock_capacity < g.resource_count()) {
        lock_capacity = std::max(g.resource_count(), 2 * lock_capacity);
        locks.reset(new std::atomic<std::uint8_t>[lock_capacity]);
      }
      for (std::size_t r = 0; r < g.resource_count(); ++r) locks[r].store(0, std::memory_order_relaxed);
    }
    if (record) records.assign(n, TaskRecord{});
    records_valid = record ? n : 0;
    for (int k = 0; k < nthreads; ++k) {
      queues[k].heap.clear();
      state[k].done = 0;
      state[k].next = -1;
      state[k].busy_ns = 0;
      state[k].steals = 0;
      state[k].lock_failures = 0;
    }
    // Each thread's block of cells: the cells of the graph's tasks in cell order, cut into
    // runs of equal weight (the sum of their tasks' weights). Neighbouring cells' particles
    // are neighbours in memory and in space, so a block's tasks touch the rows its own tasks
    // wrote before: a row written on one core and then read or written on another comes from
    // the other core's cache, several times slower than from its own. Without blocks, a
    // leaf's drift, density, force and kicks went to whichever thread unlocked them.
    block_start.assign(static_cast<std::size_t>(nthreads) + 1, std::numeric_limits<std::int32_t>::max());
    block_start[0] = std::numeric_limits<std::int32_t>::min();
    if (nthreads > 1) {
      if (cell_weight.size() < g.cell_count()) cell_weight.resize(g.cell_count(), 0.0);
      touched.clear();
      double total_weight = 0;
      for (std::size_t t = 0; t < n; ++t) {
        const std::int32_t c = cell_of(tasks[t]);
        if (c < 0) continue;
        double& w = cell_weight[std::size_t(c)];
        if (w == 0) touched.push_back(c);
        // (A cell's tasks of weight 0 count a little, so that it is listed once.)
        const double add = std::max(tasks[t].weight, 1e-300);
        w += add;
        total_weight += add;
      }
      if (!std::is_sorted(touched.begin(), touched.end())) std::sort(touched.begin(), touched.end());
      double done_weight = 0;
      int q = 0;
      for (const std::int32_t c : touched) {
        // A thread's block ends once it holds its share.
        if (q + 1 < nthreads && done_weight >= total_weight * double(q + 1) / double(nthreads)) {
          ++q;
          block_start[std::size_t(q)] = c;
        }
        done_weight += cell_weight[std::size_t(c)];
        cell_weight[std::size_t(c)] = 0;
      }
    }
    cell_free.clear();
    for (std::size_t t = 0; t < n; ++t) {
      if (g.wait_count(static_cast<TaskId>(t)) != 0) continue;
      if (cell_of(tasks[t]) < 0)  // no cell (e.g. a pass's pieces, ranges of rows)
        cell_free.push_back(TaskId(t));
      else
        queues[owner(TaskId(t), 0)].heap.push_back(ready_key(g.priority(TaskId(t)), TaskId(t)));
    }
    // Tasks without a cell, in blocks of task order.
    for (std::size_t k = 0; k < cell_free.size(); ++k)
      queues[k * std::size_t(nthreads) / cell_free.size()].heap.push_back(
          ready_key(g.priority(cell_free[k]), cell_free[k]));
    for (int k = 0; k < nthreads; ++k) {
      auto& h = queues[k].heap;
      std::make_heap(h.begin(), h.end());
      queues[k].size.store(static_cast<std::int32_t>(h.size()), std::memory_order_relaxed);
    }
    inflight.clear();
    inflight_count.store(0, std::memory_order_relaxed);
    remaining.store(static_cast<std::int64_t>(n), std::memory_order_relaxed);
    abort.store(false, std::memory_order_relaxed);
    error = nullptr;
  }
};

Scheduler::Scheduler(int threads) {
  if (threads < 1)
    throw std::invalid_argument("Scheduler: threads must be >= 1, got " + std::to_string(threads));
  impl_ = std::make_unique<Impl>(threads);
  Impl* s = impl_.get();
  s->loop_type = s->loop_types.register_type(
      "parallel_for", [s](const Task& task, int thread) { (*s->loop_body)(std::size_t(task.payload), thread); });
  impl_->workers.reserve(static_cast<std::size_t>(threads - 1));
  for (int k = 1; k < threads; ++k) impl_->workers.emplace_back([this, k] { impl_->worker_main(k); });
}

Scheduler::~Scheduler() {
  {
    std::lock_guard<std::mutex> g(impl_->control_mutex);
    impl_->stop.store(true, std::memory_order_release);
  }
  impl_->start_cv.notify_all();
  for (auto& w : impl_->workers) w.join();
}

int Scheduler::threads() const { return impl_->nthreads; }

const ScheduleStats& Scheduler::stats() const { return impl_->stats; }

std::span<const TaskRecord> Scheduler::records() const {
  return {impl_->records.data(), impl_->records_valid};
}

void Scheduler::run(TaskGraph& graph, const ScheduleOptions& options) {
  Impl& s = *impl_;
  if (s.running) throw std::logic_error("Scheduler::run: already running (a task must not call run)");
  graph.finalize(options.deterministic);
  s.stats = ScheduleStats{};
  s.stats.threads = s.nthreads;
  s.stats.tasks = graph.size();
  s.records_valid = 0;
  if (graph.empty()) return;
  s.running = true;
  s.prepare(graph, options);
  s.t0 = Clock::now();
  if (s.nthreads > 1) {
    {
      std::lock_guard<std::mutex> g(s.control_mutex);
      s.active.store(s.nthreads - 1, std::memory_order_relaxed);
      s.generation.fetch_add(1, std::memory_order_release);  // publishes the prepared run
    }
    s.start_cv.notify_all();
  }
  s.work(0);
  s.stats.wall_ns = s.now_ns();
  if (s.nthreads > 1) {
    s.linger_then_wait(s.done_cv, [&] { return s.active.load(std::memory_order_acquire) == 0; });
  }
  s.running = false;
  for (int k = 0; k < s.nthreads; ++k) {
    s.stats.busy_ns += s.state[k].busy_ns;
    s.stats.steals += s.state[k].steals;
    s.stats.lock_failures += s.state[k].lock_failures;
  }
  if (s.error) {
    s.records_valid = 0;
    std::rethrow_exception(s.error);
  }
}

void Scheduler::for_each(std::size_t n, const ParallelFor::Body& body) {
  Impl& s = *impl_;
  if (s.running) throw std::logic_error("Scheduler::for_each: already running (a task must not call it)");
  if (s.pass_log) {
    // Logged: each piece timed, the pass recorded once it is over.
    auto ns = [] { return std::chrono::duration_cast<std::chrono::nanoseconds>(Clock::now().time_since_epoch()).count(); };
    std::atomic<std::int64_t> work{0}, longest{0};
    const ParallelFor::Body timed = [&](std::size_t i, int thread) {
      const std::int64_t a = ns();
      body(i, thread);
      const std::int64_t d = ns() - a;
      work.fetch_add(d, std::memory_order_relaxed);
      for (std::int64_t m = longest.load(); d > m && !longest.compare_exchange_weak(m, d);) {
      }
    };
    std::vector<PassRecord>* log = s.pass_log;
    s.pass_log = nullptr;
    const std::int64_t start = ns();
    try {
      for_each(n, timed);
    } catch (...) {
      s.pass_log = log;
      throw;
    }
    s.pass_log = log;
    log->push_back({start, ns(), work.load(), longest.load(), n});
    return;
  }
  if (s.nthreads == 1 || n <= 1) {
    for (std::size_t i = 0; i < n; ++i) body(i, 0);
    return;
  }
  // The last graph's statistics and records stay readable (the engine reads them after its run).
  const ScheduleStats stats = s.stats;
  const std::size_t records_valid = s.records_valid;
  s.loop_graph.clear();
  for (std::size_t i = 0; i < n; ++i) s.loop_graph.add_task(s.loop_type, -1, -1, i);
  s.loop_body = &body;
  struct Restore {
    Impl& s;
    const ScheduleStats& stats;
    std::size_t records_valid;
    ~Restore() {
      s.stats = stats;
      s.records_valid = records_valid;
      s.loop_body = nullptr;
    }
  } restore{s, stats, records_valid};
  run(s.loop_graph);
}

void Scheduler::log_passes(std::vector<PassRecord>* log) { impl_->pass_log = log; }

ParallelFor Scheduler::parallel_for() {
  return ParallelFor{threads(), [this](std::size_t n, const ParallelFor::Body& body) { for_each(n, body); }};
}

// ---------------------------------------------------------------------------------------------
// Records

double busy_fraction(std::span<const TaskRecord> records, int threads, std::int64_t wall_ns) {
  if (threads <= 0 || wall_ns <= 0) return 0;
  std::int64_t busy = 0;
  for (const auto& r : records) busy += r.end_ns - r.start_ns;
  return static_cast<double>(busy) / (static_cast<double>(threads) * static_cast<double>(wall_ns));
}

void use_measured_weights(TaskGraph& graph, std::span<const TaskRecord> records) {
  if (records.size() != graph.size())
    throw std::invalid_argument("use_measured_weights: " + std::to_string(records.size()) + " records for " +
                                std::to_string(graph.size()) + " tasks");
  for (std::size_t t = 0; t < records.size(); ++t)
    graph.set_weight(static_cast<TaskId>(t), static_cast<double>(records[t].end_ns - records[t].start_ns));
}

void write_task_csv(std::ostream& out, const TaskRegistry& types, std::span<const TaskRecord> records) {
  out << "type,cell_i,cell_j,thread,start_ns,end_ns\n";
  for (const auto& r : records)
    out << types.name(r.type) << ',' << r.ci << ',' << r.cj << ',' << r.thread << ',' << r.start_ns << ','
        << r.end_ns << '\n';
}

void write_task_csv(const std::filesystem::path& path, const TaskRegistry& types,
                    std::span<const TaskRecord> records) {
  std::ostringstream text;
  write_task_csv(text, types, records);
  io::write_text_atomic(path, text.str());
}

std::string task_csv_name(long long step) { return "tasks_" + std::to_string(step) + ".csv"; }

void write_graph_csv(const std::filesystem::path& path, const TaskGraph& graph) {
  std::ostringstream text;
  text << "kind,a,b\n";
  for (const auto& [before, after] : graph.dependencies()) text << "dependency," << before << ',' << after << '\n';
  for (const auto& [task, resource] : graph.writes()) text << "write," << task << ',' << resource << '\n';
  io::write_text_atomic(path, text.str());
}

void write_pass_csv(const std::filesystem::path& path, std::span<const PassRecord> passes) {
  std::ostringstream text;
  text << "start_ns,end_ns,work_ns,longest_ns,pieces\n";
  for (const auto& p : passes)
    text << p.start_ns << ',' << p.end_ns << ',' << p.work_ns << ',' << p.longest_ns << ',' << p.pieces << '\n';
  io::write_text_atomic(path, text.str());
}

}  // namespace banyan::engine
