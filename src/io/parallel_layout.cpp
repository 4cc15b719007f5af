#include "io/parallel_layout.h"

#include <algorithm>
#include <stdexcept>
#include <string>

namespace banyan::io {

SnapshotLayout layout_by_top_cell(const TopCellCounts& counts, MPI_Comm comm) {
  constexpr int S = particles::kSpeciesCount;
  const std::size_t cells = counts[0].size();
  bool same = true;
  for (int s = 1; s < S; ++s) same = same && counts[s].size() == cells;
  // The cell count and the agreement of the species, checked on every rank together.
  std::uint64_t mine[2] = {same ? std::uint64_t(cells) : ~std::uint64_t{0}, 0};
  mine[1] = ~mine[0];
  std::uint64_t all[2] = {0, 0};
  MPI_Allreduce(mine, all, 2, MPI_UINT64_T, MPI_MAX, comm);
  const std::uint64_t largest = all[0], smallest = ~all[1];
  if (largest != smallest || largest == ~std::uint64_t{0})
    throw std::invalid_argument(
        "layout_by_top_cell: the ranks pass different numbers of top cells (or species with different "
        "numbers of cells): from " +
        std::to_string(smallest) + " to " + std::to_string(largest) +
        " (this rank: " + std::to_string(cells) + ")");

  // Cell-major per species: [s * cells + c].
  std::vector<std::uint64_t> local(S * cells), global(S * cells), before(S * cells, 0);
  for (int s = 0; s < S; ++s) std::copy(counts[s].begin(), counts[s].end(), local.begin() + s * cells);
  // MPI counts are int: reduce in pieces.
  constexpr std::size_t kPiece = std::size_t(1) << 30;
  int rank = 0;
  MPI_Comm_rank(comm, &rank);
  for (std::size_t first = 0; first < local.size(); first += kPiece) {
    const int n = int(std::min(kPiece, local.size() - first));
    MPI_Allreduce(local.data() + first, global.data() + first, n, MPI_UINT64_T, MPI_SUM, comm);
    MPI_Exscan(local.data() + first, before.data() + first, n, MPI_UINT64_T, MPI_SUM, comm);
  }
  if (rank == 0) std::fill(before.begin(), before.end(), 0);  // MPI_Exscan leaves rank 0's undefined

  SnapshotLayout out;
  out.comm = comm;
  for (int s = 0; s < S; ++s) {
    std::uint64_t offset = 0, local_first = 0;  // file row of cell c's first particle; local index
    auto& segments = out.segments[s];
    for (std::size_t c = 0; c < cells; ++c) {
      const std::uint64_t n = local[s * cells + c];
      if (n > 0) {
        const std::uint64_t file_first = offset + before[s * cells + c];
        if (!segments.empty() && segments.back().file_first + segments.back().count == file_first &&
            segments.back().local_first + segments.back().count == local_first)
          segments.back().count += n;
        else
          segments.push_back({file_first, n, local_first});
        local_first += n;
      }
      offset += global[s * cells + c];
    }
    out.total[s] = offset;
  }
  return out;
}

SnapshotLayout whole_layout(const particles::Particles& particles) {
  SnapshotLayout out;
  for (int s = 0; s < particles::kSpeciesCount; ++s) {
    out.total[s] = particles.species[s].size();
    if (out.total[s] > 0) out.segments[s].push_back({0, out.total[s], 0});
  }
  return out;
}

}  // namespace banyan::io
