// How the passes outside the task graph (the rebuild's sort and permutation, the leaves'
// measures) run on the engine's threads without the lower layers knowing the scheduler: the
// engine hands them a ParallelFor bound to its thread pool; without one they run serially.
// A pass split this way must give the same results whatever the number of workers (each
// piece writes its own outputs; sums are not split), so deterministic runs stay bitwise equal.
#pragma once

#include <algorithm>
#include <cstddef>
#include <functional>
#include <vector>

namespace banyan {

/// Runs body(i, worker) once for each i in [0, n), the pieces possibly at the same time;
/// `worker` in [0, workers) names the thread running a piece, for per-thread scratch only.
/// Pieces must not depend on each other; an exception thrown by one ends the pass (the others
/// running finish) and is rethrown by the call. Not reentrant: a piece must not call it.
struct ParallelFor {
  using Body = std::function<void(std::size_t i, int worker)>;
  /// Threads that may run pieces (1: serial).
  int workers = 1;
  /// Runs the pieces on the threads (empty: serial).
  std::function<void(std::size_t n, const Body& body)> run;

  void operator()(std::size_t n, const Body& body) const {
    if (run && workers > 1 && n > 1) return run(n, body);
    for (std::size_t i = 0; i < n; ++i) body(i, 0);
  }

  /// [0, items) cut into `count` consecutive blocks of `size` items (the last one shorter).
  struct Split {
    std::size_t size = 1, count = 0;
    std::size_t first(std::size_t block) const { return block * size; }
    std::size_t last(std::size_t block, std::size_t items) const { return std::min(items, (block + 1) * size); }
  };
  /// Blocks of `grain` items (the last one shorter), fewer and larger when that would make more
  /// than 64 a worker: pieces small enough that no one of them holds the pass up (a pass's
  /// critical path is its longest piece) and their count bounded (each costs ~1 us to hand out).
  Split split(std::size_t items, std::size_t grain) const {
    const std::size_t wanted = std::size_t(std::max(workers, 1)) * 64;
    Split out;
    out.size = std::max<std::size_t>({grain, (items + wanted - 1) / wanted, 1});
    out.count = (items + out.size - 1) / out.size;
    return out;
  }

  /// combine(... combine(init, of(block 0)), ..., of(last block)) over the blocks of
  /// split(items, grain), `of(first, last)` evaluated on the workers, combined in block order.
  /// An exact combine (min, max, or) gives the serial answer for any number of workers.
  template <class T, class Of, class Combine>
  T reduce(std::size_t items, std::size_t grain, T init, const Of& of, const Combine& combine) const {
    const Split b = split(items, grain);
    std::vector<T> part(b.count, init);
    (*this)(b.count, [&](std::size_t k, int) { part[k] = of(b.first(k), b.last(k, items)); });
    for (const T& p : part) init = combine(init, p);
    return init;
  }

  /// Runs body(first, last, worker) on each block of split(items, grain).
  void blocks(std::size_t items, std::size_t grain,
              const std::function<void(std::size_t first, std::size_t last, int worker)>& body) const {
    const Split b = split(items, grain);
    (*this)(b.count, [&](std::size_t k, int worker) { body(b.first(k), b.last(k, items), worker); });
  }
};

}  // namespace banyan
