// The integer time-line of hierarchical (power-of-two) individual time-steps.
// [time_begin, time_end] is divided into 2^kMaxTimeBins ticks; a particle on time bin b takes
// steps of 2^b ticks and is active when the current tick is a multiple of 2^b. Integer ticks
// make the hierarchy exact and restarts bitwise reproducible (as SWIFT's time-line; Schaller
// et al. 2024, MNRAS 530, 2378, section 4). A restart with a later time_end continues on a
// new time-line [old time_end, new time_end] from the old end, where every particle is
// synchronised (Engine::begin_segment): the ticks already laid out are not touched.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>

namespace banyan::timestep {

using IntegerTime = std::int64_t;
using TimeBin = std::int8_t;

/// Number of time bins; the whole run is one step of bin kMaxTimeBins.
inline constexpr int kMaxTimeBins = 56;
inline constexpr IntegerTime kMaxTicks = IntegerTime(1) << kMaxTimeBins;
/// Bin of a particle that has no time-step yet.
inline constexpr TimeBin kNoBin = -1;

/// Ticks of one step on bin `b`.
constexpr IntegerTime ticks_of_bin(int b) { return IntegerTime(1) << b; }

/// True when a particle on bin `b` ends (or begins) a step at tick `ti`.
constexpr bool is_active(int b, IntegerTime ti) { return (ti & (ticks_of_bin(b) - 1)) == 0; }

/// Highest bin b such that a step of bin b starting at `ti` stays on the hierarchy
/// (ti is a multiple of 2^b).
constexpr int max_bin_at(IntegerTime ti) {
  if (ti == 0) return kMaxTimeBins;
  int b = 0;
  while (b < kMaxTimeBins && (ti & ticks_of_bin(b)) == 0) ++b;
  return b;
}

/// Mapping between integer ticks and physical time.
struct TimeLine {
  double time_begin = 0;
  double time_end = 1;

  double time_base() const { return (time_end - time_begin) / double(kMaxTicks); }
  double time_of(IntegerTime ti) const { return time_begin + double(ti) * time_base(); }
  /// Physical length of a step on bin b.
  double dt_of_bin(int b) const { return double(ticks_of_bin(b)) * time_base(); }
  /// Largest bin whose step does not exceed dt (bin 0 when dt is below one tick).
  int bin_for_dt(double dt) const {
    if (!(dt > 0)) return 0;
    const double ticks = dt / time_base();
    if (ticks >= double(kMaxTicks)) return kMaxTimeBins;
    int b = static_cast<int>(std::floor(std::log2(ticks)));
    b = std::clamp(b, 0, kMaxTimeBins);
    while (b > 0 && dt_of_bin(b) > dt) --b;
    while (b < kMaxTimeBins && dt_of_bin(b + 1) <= dt) ++b;
    return b;
  }
  /// Tick nearest to physical time t (clamped to the run).
  IntegerTime tick_of(double t) const {
    double x = std::round((t - time_begin) / time_base());
    return static_cast<IntegerTime>(std::clamp(x, 0.0, double(kMaxTicks)));
  }
};

/// Tick of the first output time first + k delta strictly after tick `after` (kMaxTicks: the end).
inline IntegerTime next_output_tick(const TimeLine& tl, double first, double delta, IntegerTime after) {
  const double t = tl.time_of(after);
  double k = std::max(0.0, std::floor((t - first) / delta) + 1);
  for (;; k += 1) {
    const double tk = first + k * delta;
    if (tk >= tl.time_end) return kMaxTicks;
    const IntegerTime ti = tl.tick_of(tk);
    if (ti > after) return ti;
  }
}

}  // namespace banyan::timestep
