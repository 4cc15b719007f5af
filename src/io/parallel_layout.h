// Where each rank's particles go in a snapshot written collectively by many ranks (issue #14).
// A snapshot holds every species as one set of datasets (the one-rank layout: yt, h5py and the
// XDMF sidecars read it unchanged). Each rank writes its particles of a species as a few
// segments of consecutive rows. The file order is top-cell index order, then the ranks' order
// within a cell, then the particles' order on their rank: when every top cell lives on one rank
// and each rank's store holds its cells contiguously in cell order (as Space sorts them), the
// file is the same for any number of ranks.
#pragma once

#include <mpi.h>

#include <array>
#include <cstdint>
#include <vector>

#include "particles/particle_store.h"

namespace banyan::io {

/// Rows [file_first, file_first + count) of a species' datasets hold this rank's particles
/// [local_first, local_first + count) of that species.
struct FileSegment {
  std::uint64_t file_first = 0, count = 0, local_first = 0;
  bool operator==(const FileSegment&) const = default;
};

/// Every rank's part of one snapshot.
struct SnapshotLayout {
  /// The ranks that write the file together; MPI_COMM_NULL: this process writes it alone.
  MPI_Comm comm = MPI_COMM_NULL;
  /// Rows of each species' datasets (particles over all ranks), the same on every rank.
  std::array<std::uint64_t, particles::kSpeciesCount> total{};
  /// This rank's segments per species, in increasing file order; together they hold each of its
  /// particles once.
  std::array<std::vector<FileSegment>, particles::kSpeciesCount> segments;
  /// Most rows one rank writes per dataset in one collective write (the writer's buffer); 0:
  /// io::kBlockRows. Tests set it small to make ranks write in several, unequal, rounds.
  std::uint64_t max_rows_per_write = 0;
};

/// Particles per top cell of this rank, per species: counts[s][c] particles of species s in top
/// cell c, stored contiguously in cell order (cells it does not hold count 0).
using TopCellCounts = std::array<std::vector<std::uint64_t>, particles::kSpeciesCount>;

/// The layout of a file in top-cell order from each rank's counts per top cell (collective over
/// `comm`): global counts per cell (MPI_Allreduce), the ranks before this one in each cell
/// (MPI_Exscan), offsets by a prefix sum over cells; the segments of consecutive cells are
/// merged. Every rank must pass the same number of cells per species, else every rank throws
/// std::invalid_argument.
SnapshotLayout layout_by_top_cell(const TopCellCounts& counts, MPI_Comm comm);

/// The layout of one process writing all of `particles` in store order (one segment per
/// non-empty species): what the serial writer uses. Local.
SnapshotLayout whole_layout(const particles::Particles& particles);

}  // namespace banyan::io
