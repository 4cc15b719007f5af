// banyan tradeoff: what a setting's run wrote (its snapshots, statistics.csv, run.log) and the
// errors measured from them against the reference run. Internal to the tradeoff command.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <limits>
#include <string>
#include <vector>

#include "app/commands/tradeoff.h"

namespace banyan::app::tradeoff {

using Vec3 = std::array<double, 3>;
inline constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

/// `s` cut at each `sep` (an empty piece between two separators kept).
std::vector<std::string> split(const std::string& s, char sep);

// ---------------------------------------------------------------------------------------
// What a run wrote
// ---------------------------------------------------------------------------------------

/// The particles of one snapshot, both species, in file order (gas first).
struct Snapshot {
  double time = 0;
  int dimension = 3;
  Vec3 box{1, 1, 1};
  std::vector<std::uint64_t> ids;
  std::vector<Vec3> x, v, a;
  std::vector<double> rho;  ///< gas only (the first n_gas entries)
  std::vector<double> h;    ///< gas smoothing lengths (the first n_gas entries)
  std::size_t n_gas = 0;
  bool has_acceleration = false;
};
Snapshot read_snapshot(const std::filesystem::path& file);

/// The snapshots of a run folder, by index.
std::vector<std::filesystem::path> snapshots_in(const std::filesystem::path& dir, const std::string& basename);

/// Columns of statistics.csv we need, one entry per row.
struct EnergyHistory {
  std::vector<double> e_tot, e_scale;  ///< e_tot and |e_kin| + |e_int| + |e_pot|
};
EnergyHistory read_statistics(const std::filesystem::path& file);

/// What run.log says: steps, particle-updates, the summary's memory estimate, VmHWM.
struct LogFacts {
  long long steps = 0;
  double updates = 0;
  double particle_mib = kNaN;
  double peak_mib = kNaN;
};
LogFacts read_log(const std::filesystem::path& file);

// ---------------------------------------------------------------------------------------
// Errors
// ---------------------------------------------------------------------------------------

/// True when `s` and `ref` start from the same particles: the same IDs at the same positions
/// (to 1e-12 of the box). A knob that changes the initial conditions (InitialConditions:n or
/// seed, the lattice) leaves nothing to compare particle by particle.
bool same_initial_conditions(const Snapshot& s, const Snapshot& ref);

/// |a - a_ref| / |a_ref| over matched particles. Particles whose reference acceleration is
/// below 1e-6 of the largest are left out: at rest in a uniform medium (Sedov's background) a
/// is round-off and a relative error of it means nothing.
Spread acceleration_errors(const Snapshot& s, const Snapshot& ref);

/// |e_tot(t) - e_tot(0)| / |e_tot(0)| over the rows of statistics.csv (normalised by |e_kin| +
/// |e_int| + |e_pot| at t = 0 when e_tot(0) is zero): the largest over the run, and the last.
struct Drift {
  double max = kNaN, end = kNaN;
};
Drift energy_drift(const EnergyHistory& h);

/// The final snapshot against the reference's, over matched IDs: sum |rho - rho_ref| / sum
/// rho_ref (gas), and the mean distance |x - x_ref| (nearest periodic image) in units of the
/// reference's rms distance from its centroid.
struct FinalDifference {
  double rho = kNaN, pos = kNaN;
};
FinalDifference final_difference(const Snapshot& s, const Snapshot& ref, bool periodic);

}  // namespace banyan::app::tradeoff
