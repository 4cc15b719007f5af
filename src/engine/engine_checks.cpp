// The NaN detector of Scheduler:check_finite: every value before the first graph, the cells of
// each task right after it ran, and the dump written before the run stops (engine.h).
#include <cmath>
#include <sstream>

#include "base/error.h"
#include "engine/engine.h"
#include "io/snapshot.h"

namespace banyan::engine {

using particles::Field;

namespace {

/// Index of the first non-finite value of x[first, last), or last when all are finite. Blocks
/// are tested without a branch per value: x * 0 is 0 for a finite x and NaN for NaN and +-inf,
/// so a block's sum of x * 0 is 0 unless it holds one. Eight partial sums (the loop
/// vectorises without waiting on one sum); only a failing block is searched.
std::size_t find_non_finite(const double* x, std::size_t first, std::size_t last) {
  constexpr std::size_t kBlock = 512;
  for (std::size_t b = first; b < last; b += kBlock) {
    const std::size_t e = std::min(last, b + kBlock);
    double sums[8] = {0, 0, 0, 0, 0, 0, 0, 0};
    std::size_t i = b;
    for (; i + 8 <= e; i += 8)
      for (int k = 0; k < 8; ++k) sums[k] += x[i + k] * 0.0;
    for (; i < e; ++i) sums[0] += x[i] * 0.0;
    double sum = 0;
    for (double s : sums) sum += s;
    if (sum == 0) continue;
    for (i = b; i < e; ++i)
      if (!std::isfinite(x[i])) return i;
  }
  return last;
}

/// Text of a non-finite value: "non-finite Velocities[1]=nan of particle ID 77 (PartType1)".
std::string describe_non_finite(const particles::ParticleStore& store, int species, Field field,
                                int component, std::size_t i) {
  std::ostringstream os;
  os << "non-finite " << particles::info(field).name << "[" << component
     << "]=" << store.data<double>(field, component)[i] << " of particle ID "
     << store.data<std::uint64_t>(Field::particle_ids)[i] << " (PartType" << species << ")";
  return os.str();
}

}  // namespace

void Engine::check_finite(const std::string& where) {
  if (!check_finite_) return;
  // Several ranks: this rank's particles (a proxy is its owner's to check).
  std::vector<std::pair<std::size_t, std::size_t>> ranges;
  for (int s = 0; s < particles::kSpeciesCount; ++s) {
    const auto& store = particles_.species[s];
    ranges.clear();
    if (comm_ == MPI_COMM_NULL) {
      ranges.emplace_back(0, store.size());
    } else {
      for (auto t : space_.top_cells())
        if (space_.is_local(t)) {
          const auto& c = space_.cells()[t];
          ranges.emplace_back(c.first[s], c.first[s] + c.count[s]);
        }
    }
    for (Field f : store.fields()) {
      if (particles::info(f).type != particles::DataType::f64) continue;
      for (int c = 0; c < particles::info(f).components; ++c)
        for (const auto& [first, last] : ranges) {
          const std::size_t i = find_non_finite(store.data<double>(f, c), first, last);
          if (i < last) fail_non_finite(describe_non_finite(store, s, f, c, i), where);
        }
    }
  }
}

void Engine::check_task(TaskId id, const Task& task) const {
  // A task is checked on its cells when it is ordered against every other task writing them:
  // it locks them (resources), or dependencies put it between their writers (init, ghost,
  // kicks). One with neither (the gravity multipole build, which only reads particles) could
  // see a value that a task of another module is writing at that moment and be blamed for it:
  // it is not checked here, and run_tasks checks every value after its graph instead.
  if (task.ci < 0 || (!tasks_own_cells_ && graph_.resources(id).empty() && graph_.wait_count(id) == 0 &&
                      graph_.successors(id).empty())) {
    unchecked_tasks_.store(true, std::memory_order_relaxed);
    return;
  }
  const auto& cells = space_.cells();
  for (const std::int32_t c : {task.ci, task.cj == task.ci ? -1 : task.cj}) {
    if (c < 0 || static_cast<std::size_t>(c) >= cells.size()) continue;
    const auto& cell = cells[static_cast<std::size_t>(c)];
    if (cell.foreign) continue;  // a proxy: its owner checks it
    for (const auto& col : float_columns_) {
      const std::size_t first = cell.first[col.species], last = first + cell.count[col.species];
      const std::size_t i = find_non_finite(col.data, first, last);
      if (i < last)
        throw NonFiniteValue(
            describe_non_finite(particles_.species[col.species], col.species, col.field, col.component, i));
    }
  }
}

void Engine::fail_non_finite(const std::string& what, const std::string& where) {
  std::ostringstream os;
  os << what << " at step " << state_.step << ", t=" << time() << ", " << where;
  // The state as the engine holds it (positions at the last drift, velocities at the half
  // step), every field: what is needed to look at the neighbourhood of the particle.
  // Several ranks: each rank that stops dumps what it holds (its particles and proxies), alone.
  const auto dump = options_.output_dir / (comm_ == MPI_COMM_NULL ? std::string("dump_nonfinite.hdf5")
                                                                  : "dump_nonfinite_rank" + std::to_string(rank_) + ".hdf5");
  if (rank_ != 0) std::filesystem::create_directories(options_.output_dir);
  try {
    io::SnapshotInfo info = snapshot_info(time());
    info.output_index = -1;
    info.all_fields = true;
    io::write_snapshot(dump, scene_, particles_, info, scene_.params.get_bool("Snapshots", "xdmf"));
    os << "; state dumped to " << dump.string();
  } catch (const std::exception& e) {
    os << "; the dump snapshot " << dump.string() << " could not be written: " << e.what();
  }
  log(os.str(), false);
  throw NumericalError(os.str());
}

}  // namespace banyan::engine
