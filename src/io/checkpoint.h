// Checkpoints: the complete state of a run (parameters, integrator state, every allocated
// particle field, bitwise) in one binary file with a checksum, written atomically.
#pragma once

#include <cstdint>
#include <filesystem>
#include <span>
#include <string>
#include <vector>

#include "particles/particle_store.h"

namespace banyan::io {

/// The integrator's state beside the particles.
struct RunState {
  long long step = 0;
  std::int64_t ti_current = 0;
  int next_snapshot_index = 0;
  std::int64_t ti_next_snapshot = 0;
  std::int64_t ti_next_statistics = 0;
  double wall_seconds = 0;             ///< wall time used by the run so far (all sessions)
  std::uint64_t statistics_bytes = 0;  ///< length of statistics.csv at the checkpoint
  /// The segment of the time-line the ticks count in: [0, 2^56] maps to [segment_begin,
  /// segment_end]. The first is [time_begin, time_end]; a restart with a later time_end
  /// appends [old time_end, new time_end]. Both 0 (unset): [time_begin, time_end] of the
  /// parameters (checkpoints of version 3).
  double segment_begin = 0;
  double segment_end = 0;
};

/// Everything a checkpoint holds.
struct Checkpoint {
  std::string parameters_yaml;  ///< used_parameters.yml of the run
  RunState state;
  particles::Particles particles;
  std::vector<std::byte> space_state;  ///< the tree of cells (Space::serialize)
};

/// Name of the checkpoint file inside a checkpoint folder.
std::filesystem::path checkpoint_file(const std::filesystem::path& dir);

/// Writes `dir/checkpoint.bin` (or `dir/file_name`) atomically (temporary name, fsync, rename).
void write_checkpoint(const std::filesystem::path& dir, const std::string& parameters_yaml,
                      const RunState& state, const particles::Particles& particles,
                      std::span<const std::byte> space_state = {}, const std::string& file_name = "checkpoint.bin");

/// A checkpoint written by several ranks is one file per rank, `checkpoint_R_of_N.bin`, each in
/// the format above with the rank's particles and, as space state, kCellTreesMagic, a header
/// (its length first, as a 64-bit count) and self-delimiting records, one per top cell: the
/// parts of one checkpoint are joined by keeping one header and every part's records.
inline constexpr char kCellTreesMagic[8] = {'B', 'N', 'Y', 'T', 'R', 'E', 'E', '1'};
std::string checkpoint_part_name(int rank, int ranks);

/// What a rank of `ranks` reads to resume: a one-rank checkpoint whole, or of a checkpoint of
/// N parts the parts rank, rank + ranks, ... joined (none: part 0's parameters and state
/// alone). `dir`: the checkpoint folder or the output folder holding it. InputError when there
/// is none, when parts are missing or belong to different checkpoints, or when both kinds are
/// there.
Checkpoint read_checkpoint_share(const std::filesystem::path& dir, int rank, int ranks,
                                 const std::string& subdir = "checkpoint");

/// Reads and verifies a one-rank checkpoint (magic, version, sizes, checksum). A truncated or corrupt
/// file is refused with InputError naming it. `dir` may be the checkpoint folder or the run's
/// output folder holding it.
Checkpoint read_checkpoint(const std::filesystem::path& dir, const std::string& subdir = "checkpoint");

}  // namespace banyan::io
