// What the engine's own per-leaf tasks do to a cell's particles (the modules' parts are theirs):
// the drift to the graph's target tick, the zeroing of the accumulators of the active particles,
// the closing and opening kicks, and the new time bins.
#include <sstream>

#include "base/error.h"
#include "engine/engine.h"

namespace banyan::engine {

using particles::Field;
using timestep::IntegerTime;

void Engine::drift_cell(space::CellIndex leaf) {
  // From the leaf's own tick: leaves not read by a step stay where they were (drift on demand).
  space::Cell& cell = space_.cells()[leaf];
  const IntegerTime target = drift_target_;
  const double dt = double(target - cell.ti_drift) * timeline_.time_base();
  for (int s = 0; s < particles::kSpeciesCount; ++s) {
    auto& store = particles_.species[s];
    for (int d = 0; d < scene_.dimension; ++d) {
      double* x = store.data<double>(Field::coordinates, d);
      const double* v = store.data<double>(Field::velocities, d);
      for (std::size_t i = cell.first[s]; i < cell.first[s] + cell.count[s]; ++i) x[i] += v[i] * dt;
    }
  }
  for (auto& m : modules_) m->drift_cell(cell, dt, target);
  cell.ti_drift = target;
  if (!rows_drift_.empty()) rows_drift_[std::size_t(leaf)] = target;
  mark_changed(leaf, kDrifted);
  space_.measure_positions(particles_, leaf);
}

void Engine::init_cell(const space::Cell& cell) {
  for (int s = 0; s < particles::kSpeciesCount; ++s) {
    auto& store = particles_.species[s];
    for (std::size_t i = cell.first[s]; i < cell.first[s] + cell.count[s]; ++i) {
      if (!is_active(store, i, ti_force_)) continue;
      for (int d = 0; d < 3; ++d) store.data<double>(Field::acceleration, d)[i] = 0;
      if (store.has(Field::potential)) store.data<double>(Field::potential)[i] = 0;
      for (const auto& m : modules_) m->init_particle(store, i);
    }
  }
}

void Engine::kick_cell(const space::Cell& cell, bool opening, bool replay) {
  // Closing kick: the second half of the step [ti_begin, ti_end] that ends now. Opening kick:
  // the first half of the next step, on the particle's new time bin.
  for (int s = 0; s < particles::kSpeciesCount; ++s) {
    auto& store = particles_.species[s];
    const auto* bin = store.data<std::int8_t>(Field::time_bin);
    auto* begin = store.data<std::int64_t>(Field::ti_begin);
    auto* end = store.data<std::int64_t>(Field::ti_end);
    for (std::size_t i = cell.first[s]; i < cell.first[s] + cell.count[s]; ++i) {
      if (end[i] != ti_force_) continue;
      double half;
      if (opening) {
        begin[i] = ti_force_;
        end[i] = ti_force_ + timestep::ticks_of_bin(bin[i]);
        half = 0.5 * timeline_.dt_of_bin(bin[i]);
      } else {
        half = 0.5 * double(end[i] - begin[i]) * timeline_.time_base();
      }
      for (int d = 0; d < 3; ++d)
        store.data<double>(Field::velocities, d)[i] += store.data<double>(Field::acceleration, d)[i] * half;
      for (std::size_t k = 0; k < modules_.size(); ++k)
        if (!replay || replays_kick_[k]) modules_[k]->kick_particle(store, i, half, !opening);
    }
  }
}

void Engine::timestep_cell(const space::Cell& cell) {
  const int bin_cap = std::min(max_bin_, timestep::max_bin_at(ti_force_));
  for (int s = 0; s < particles::kSpeciesCount; ++s) {
    auto& store = particles_.species[s];
    auto* bin = store.data<std::int8_t>(Field::time_bin);
    for (std::size_t i = cell.first[s]; i < cell.first[s] + cell.count[s]; ++i) {
      if (!is_active(store, i, ti_force_)) continue;
      double dt = scene_.time.dt_max;
      for (const auto& m : modules_) {
        // A NaN limit must not be dropped (std::min would keep dt): it stops the run below.
        const double dt_m = m->max_timestep(store, i);
        if (!(dt_m >= dt)) dt = dt_m;
      }
      if (!(dt >= scene_.time.dt_min)) {
        std::ostringstream os;
        os << "particle ID " << store.data<std::uint64_t>(Field::particle_ids)[i] << " (PartType" << s
           << ") needs a time-step of " << dt << " < TimeIntegration:dt_min=" << scene_.time.dt_min
           << " at t=" << timeline_.time_of(ti_force_) << ", step " << state_.step
           << " (lower dt_min, or check the initial conditions near this particle)";
        throw NumericalError(os.str());
      }
      bin[i] = static_cast<std::int8_t>(std::min(bin_cap, timeline_.bin_for_dt(dt)));
    }
  }
}

}  // namespace banyan::engine
