// Global conserved quantities of the particle system, one row of statistics.csv per call.
#pragma once

#include <array>
#include <string>

#include "particles/particle_store.h"

namespace banyan::engine {

/// Energies, momentum, angular momentum and mass of all particles.
struct GlobalStatistics {
  double e_kin = 0, e_int = 0, e_pot = 0;
  std::array<double, 3> momentum{0, 0, 0};
  std::array<double, 3> angular_momentum{0, 0, 0};
  double mass = 0;
  double e_tot() const { return e_kin + e_int + e_pot; }
};

/// Kinetic and internal energy, momentum, angular momentum and mass, summed over both species
/// in a fixed order (deterministic). e_pot is left 0: the physics modules provide it.
GlobalStatistics compute_statistics(const particles::Particles& particles);

/// Header of statistics.csv. The engine writes a row only where every particle ends its step
/// (the first such step end at or after each Statistics:delta_time), so that every energy in
/// it is of one time (Engine::write_outputs_at).
std::string statistics_csv_header();
/// One row of statistics.csv.
std::string statistics_csv_row(long long step, double time, double dt, const GlobalStatistics& s,
                               long long n_updated, double wall_s);

}  // namespace banyan::engine
