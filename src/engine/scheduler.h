// Runs a TaskGraph on a pool of threads. Each thread has a ready queue ordered by priority
// (longest remaining critical path first); a thread takes the best task of its own queue whose
// resources it can lock, else steals from the others'. A task whose resources are taken is
// skipped, not waited for, so conflicts never deadlock (every lock is a try-lock, released in
// full on failure). Each run gives every thread a block of cells (the cells of its tasks in
// cell order, cut into runs of equal task weight): a task goes to the queue of the thread whose
// block holds its cell, so that a cell's tasks run on the core whose cache holds its rows. Of
// the tasks a finished task unlocks, the best one of its own block runs next on the same
// thread (a continuation, not stealable: chains stay on one core). Idle threads back off
// exponentially, then yield, then sleep.
//
// Deterministic mode chains the writers of each resource in insertion order (see
// TaskGraph::finalize), so accumulations into a cell happen in the same order whatever the
// number of threads: with task functions that do not use their `thread` argument for results,
// the results are bitwise identical for any thread count. Without it, writers of a resource
// run one at a time but in any order, so floating-point sums may differ in the last bits
// between runs.
//
// The pool's threads sleep between runs; the thread that calls run() works as thread 0.
#pragma once

#include <cstdint>
#include <exception>
#include <filesystem>
#include <functional>
#include <memory>
#include <ostream>
#include <span>
#include <string>
#include <vector>

#include "base/parallel.h"
#include "engine/task_graph.h"

namespace banyan::engine {

/// A check run after a task (e.g. that the values it wrote are finite): called on the thread
/// that ran task `id` right after the task's function returns (for an asynchronous task, after
/// its poll reports it done), while the task still holds its resources and before any task it
/// unlocks starts. An exception it throws fails the task, as one thrown by the task itself.
using TaskCheck = std::function<void(TaskId id, const Task& task)>;

/// How Scheduler::run executes a graph.
struct ScheduleOptions {
  /// Order conflicting tasks by insertion (bitwise-reproducible results for any thread count).
  bool deterministic = false;
  /// Keep a TaskRecord per task (two clock reads per task).
  bool record = false;
  /// Run after every task when set (empty: nothing is called, no cost).
  TaskCheck after_task;
};

/// When and where one task ran; times are steady_clock nanoseconds since the start of run().
/// For an asynchronous task (one with a poll), end_ns is when the poll reported it done.
struct TaskRecord {
  TaskTypeId type = 0;
  std::int32_t ci = -1, cj = -1;
  std::int32_t thread = -1;
  std::int64_t start_ns = 0, end_ns = 0;
};

/// One for_each call, when a log is set (Scheduler::log_passes): steady_clock nanoseconds.
struct PassRecord {
  std::int64_t start_ns = 0, end_ns = 0;
  /// Sum of the pieces' durations, and the longest piece.
  std::int64_t work_ns = 0, longest_ns = 0;
  std::size_t pieces = 0;
};

/// Summary of the last run.
struct ScheduleStats {
  int threads = 0;
  std::size_t tasks = 0;
  /// Time from the start of run() to the end of the last task.
  std::int64_t wall_ns = 0;
  /// Sum of task durations (only when recording, else 0); of an asynchronous task, the time of
  /// its function and of the poll that found it done (not the time it waited in flight).
  std::int64_t busy_ns = 0;
  /// Tasks a thread took from another thread's queue.
  std::uint64_t steals = 0;
  /// Times a ready task was skipped because another task held one of its resources.
  std::uint64_t lock_failures = 0;
  /// busy_ns / (threads * wall_ns): the fraction of the threads' time spent in tasks.
  double busy_fraction() const;
};

/// Where a task failed: a base of the exception Scheduler::run rethrows, so a caller can catch
/// `const TaskFailure&` for the task, or the original kind (e.g. NumericalError) for the exit code.
class TaskFailure {
 public:
  /// Records task `task` of type `type_name` on cells ci, cj, which threw `cause`.
  TaskFailure(TaskId task, std::string type_name, std::int32_t ci, std::int32_t cj, std::exception_ptr cause)
      : task_(task), type_name_(std::move(type_name)), ci_(ci), cj_(cj), cause_(std::move(cause)) {}
  virtual ~TaskFailure() = default;
  /// Index of the task in its graph.
  TaskId task() const { return task_; }
  /// Name of the task's type.
  const std::string& type_name() const { return type_name_; }
  /// First cell of the task (-1 if none).
  std::int32_t ci() const { return ci_; }
  /// Second cell of the task (-1 if none).
  std::int32_t cj() const { return cj_; }
  /// The exception the task threw, unchanged.
  std::exception_ptr cause() const { return cause_; }

 private:
  TaskId task_;
  std::string type_name_;
  std::int32_t ci_, cj_;
  std::exception_ptr cause_;
};

/// The exception run() rethrows: of the task's error kind `Base` (banyan::NumericalError,
/// banyan::InputError, else std::runtime_error), message "task N (type, cells) failed: what".
template <class Base>
class TaskErrorOf : public Base, public TaskFailure {
 public:
  /// An error with `message`, thrown by the task `where` describes.
  TaskErrorOf(const std::string& message, TaskFailure where) : Base(message), TaskFailure(std::move(where)) {}
};

/// A pool of threads that runs task graphs.
class Scheduler {
 public:
  /// A pool of `threads` threads (>= 1; the caller of run() is one of them).
  explicit Scheduler(int threads);
  /// Stops and joins the threads.
  ~Scheduler();
  Scheduler(const Scheduler&) = delete;
  Scheduler& operator=(const Scheduler&) = delete;

  /// Number of threads, the calling thread included.
  int threads() const;
  /// Finalizes `graph` in the requested mode (a no-op when unchanged) and runs every task
  /// once, dependencies and conflicts respected; returns when all are done. If a task throws,
  /// no new task starts, the running ones finish, and the first error is rethrown as a
  /// TaskErrorOf<...> naming the task. Not reentrant (a task must not call run).
  void run(TaskGraph& graph, const ScheduleOptions& options = {});
  /// Runs body(i, thread) for each i in [0, n) as independent tasks on the pool (serially when
  /// one thread or one piece); the statistics and records of the last run() are kept. Not
  /// reentrant, as run(); an exception from a piece is rethrown as run() rethrows a task's.
  void for_each(std::size_t n, const ParallelFor::Body& body);
  /// A ParallelFor running on this pool (valid while the scheduler lives).
  ParallelFor parallel_for();
  /// From now on each for_each appends its PassRecord to `*log` (two clock reads a piece);
  /// nullptr stops it. For the task dumps' picture of a whole step.
  void log_passes(std::vector<PassRecord>* log);
  /// Statistics of the last run.
  const ScheduleStats& stats() const;
  /// Records of the last run, indexed by task id (empty unless it ran with record = true).
  std::span<const TaskRecord> records() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

/// busy time / (threads * wall_ns) of a set of records.
double busy_fraction(std::span<const TaskRecord> records, int threads, std::int64_t wall_ns);
/// Sets every task's weight to its duration in `records` (same graph, unchanged since), so the
/// next run orders ready tasks by measured critical path.
void use_measured_weights(TaskGraph& graph, std::span<const TaskRecord> records);

/// Writes records as CSV: header "type,cell_i,cell_j,thread,start_ns,end_ns", one row per task
/// in task order, the type by name.
void write_task_csv(std::ostream& out, const TaskRegistry& types, std::span<const TaskRecord> records);
/// Writes the CSV to `path` atomically (written aside, renamed into place).
void write_task_csv(const std::filesystem::path& path, const TaskRegistry& types,
                    std::span<const TaskRecord> records);
/// File name of the task records of step `step`: "tasks_STEP.csv".
std::string task_csv_name(long long step);
/// Writes a graph's dependencies and resource writes as CSV: header "kind,a,b", rows
/// "dependency,BEFORE,AFTER" and "write,TASK,RESOURCE" (task ids as in the records), atomically.
void write_graph_csv(const std::filesystem::path& path, const TaskGraph& graph);
/// Writes pass records as CSV: header "start_ns,end_ns,work_ns,longest_ns,pieces", atomically.
void write_pass_csv(const std::filesystem::path& path, std::span<const PassRecord> passes);

}  // namespace banyan::engine
