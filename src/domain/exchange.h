// Particles over MPI ranks (SWIFT's way): every rank holds the same top-level grid and the owner
// of each top cell (domain/partition.h); a particle lives on the rank that owns the top cell its
// position falls in. This layer computes each particle's destination, moves particles there
// (MPI_Alltoallv of every field of every species, as bytes), makes the first distribution of
// initial conditions read or generated in slabs, and provides the global checks and reductions
// whose results do not depend on the number of ranks.
//
// Every function here is collective over `comm` unless it says otherwise: all ranks call it, in
// the same order. Errors that one rank finds (a bad destination, a field set that differs between
// ranks, a count MPI cannot express) are agreed first and thrown on every rank as ExchangeError,
// so no rank is left waiting in a collective the others skipped.
#pragma once

#include <mpi.h>

#include <array>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <span>
#include <stdexcept>
#include <string>
#include <vector>

#include "particles/particle_store.h"

namespace banyan::space {
class Space;
struct SpaceSettings;
struct TopGeometry;
}

namespace banyan::domain {

/// An internal error of the exchange layer (exit code 1), thrown on every rank of the
/// communicator with the same message, which names the rank that found it.
class ExchangeError : public std::logic_error {
 public:
  using std::logic_error::logic_error;
};

/// The geometry of the top-level grid: the same on every rank.
struct TopGrid {
  int dimension = 3;
  bool periodic = true;
  std::array<double, 3> box{1, 1, 1};  ///< periodic box sides (positions wrap into [0, box))
  std::array<int, 3> dims{1, 1, 1};    ///< top cells per dimension (1 beyond `dimension`)
  std::array<double, 3> origin{0, 0, 0};
  std::array<double, 3> width{1, 1, 1};

  std::size_t cells() const { return std::size_t(dims[0]) * dims[1] * dims[2]; }
  /// Index i + nx (j + ny k) of the top cell holding position `x`, exactly as Space::rebuild
  /// assigns it: periodic coordinates wrapped into [0, L) first (as rebuild wraps them), then
  /// floor((x - origin) / width) clamped to the grid, so an open box's stragglers go to its
  /// edge cells. Local (not collective).
  std::size_t cell_of(const std::array<double, 3>& x) const;
};

/// The grid of a built space (Space::rebuild done). Local.
TopGrid top_grid_of(const space::Space& space);
/// The grid a space with `settings` builds on `geometry` (Space::top_grid). Local.
TopGrid top_grid_of(const space::SpaceSettings& settings, const space::TopGeometry& geometry);

/// Smallest and largest coordinate per dimension over all ranks' particles (+inf / -inf where
/// there are none): what an open box's grid is sized from. Exact (MPI_MIN / MPI_MAX).
struct Bounds {
  std::array<double, 3> lo, hi;
};
Bounds global_bounds(const particles::Particles& local, int dimension, MPI_Comm comm);

/// Destination rank of every local particle, per species, in store order.
struct Destinations {
  std::array<std::vector<std::int32_t>, particles::kSpeciesCount> rank;
};

/// The owner of each local particle's top cell: owner[grid.cell_of(x)]. `owner` has one entry
/// per top cell (grid.cells()). Local; throws ExchangeError when owner has the wrong size.
Destinations owner_of_particles(const particles::Particles& local, const TopGrid& grid,
                                std::span<const std::int32_t> owner);

struct ExchangeOptions {
  /// Most particles one rank sends to one other rank in one MPI_Alltoallv (larger transfers go
  /// in rounds). MPI counts and displacements are int: 0 means INT_MAX / ranks, the most that
  /// keeps every count and displacement of a round within int. Tests set it small to exercise
  /// the rounds.
  std::int64_t max_particles_per_message = 0;
  /// Sort each species by ParticleIDs afterwards (see exchange_particles). A caller that puts
  /// the particles in an order of its own next (Space::rebuild: by top cell, then by ID) skips
  /// the sort; the order is then the kept particles in their order, then the received ones by
  /// source rank in the sender's order.
  bool sort_by_id = true;
  /// When set, the rows this rank keeps are not copied: each store is left as it is, the kept
  /// rows' indices (in the order they would take) go to pending->kept and the received rows
  /// to pending->arrivals, and the caller puts them together (Space::rebuild, sorting them
  /// into cells in the same pass). Needs sort_by_id false (else ExchangeError).
  particles::PendingRows* pending = nullptr;
};

/// What an exchange did on this rank.
struct ExchangeReport {
  std::int64_t kept = 0;      ///< particles whose destination was this rank
  std::int64_t sent = 0;      ///< particles sent to other ranks
  std::int64_t received = 0;  ///< particles received from other ranks
  int rounds = 0;             ///< MPI_Alltoallv rounds per field (0 when nothing moved anywhere)
};

/// Moves every particle to its destination rank. Per species: the counts first
/// (MPI_Alltoall), then one MPI_Alltoallv per field (every allocated field, all components, as
/// bytes; per round when counts exceed ExchangeOptions) of the particles that change rank (those
/// that stay are copied). The particles are laid out as those kept first, then the received ones by source rank in the sender's order,
/// then each species is sorted by ParticleIDs unless the options say not (see exchange.cpp). Every rank must hold the same fields per species (else ExchangeError
/// naming the ranks and fields); destinations must match the store sizes and lie in [0, ranks).
/// A rank may hold or receive no particles.
ExchangeReport exchange_particles(particles::Particles& local, const Destinations& destinations,
                                  MPI_Comm comm, const ExchangeOptions& options = {});

/// Copies to make of local particles: per species, entry k sends particle index[k] of the
/// store to rank rank[k]. A particle may be listed for several ranks (each gets a copy) or for
/// none (it is dropped); listed for this rank, it stays.
struct Copies {
  std::array<std::vector<std::size_t>, particles::kSpeciesCount> index;
  std::array<std::vector<std::int32_t>, particles::kSpeciesCount> rank;
  /// Where receivers keep copies they hold (a rebuild keeping the proxies that stay:
  /// rebuild_copies): per rank r, the copies this rank did not send to r because r keeps its
  /// own, and the copies this rank keeps of particles r sent it before. exchange_copies checks
  /// that every rank keeps what the others did not send it. Empty: nothing kept that way.
  std::vector<std::int64_t> not_sent, kept_from;
};

/// exchange_particles for copies: every rank ends with the copies sent to it (those it kept
/// first, in entry order, then the received ones by source rank, in the sender's entry order,
/// or sorted by ParticleIDs as the options say). Indices must lie in the stores and ranks in
/// [0, ranks) (else ExchangeError on every rank, naming the rank and the entry).
ExchangeReport exchange_copies(particles::Particles& local, const Copies& copies, MPI_Comm comm,
                               const ExchangeOptions& options = {});

/// [first, first + count) of a set of `n` particles cut into `size` slabs: rank r gets
/// [n r / size, n (r + 1) / size). Local.
struct SlabRange {
  std::uint64_t first = 0, count = 0;
};
SlabRange slab_range(std::uint64_t n, int rank, int size);

/// This rank's slab of a full particle set (per species, in the set's order), for sets built
/// identically on every rank by a deterministic generator. Local.
particles::Particles slab_of(const particles::Particles& all, int rank, int size);

/// The first distribution: each rank passes what it holds (its slab of the generator's or the
/// file's order, or everything on rank 0 and nothing elsewhere) and gets back the particles of
/// the top cells it owns, sorted by ID per species.
particles::Particles distribute_initial_conditions(particles::Particles held, const TopGrid& grid,
                                                   std::span<const std::int32_t> owner, MPI_Comm comm,
                                                   const ExchangeOptions& options = {});

/// Particles per species over all ranks, and their total.
struct GlobalCount {
  std::array<std::int64_t, particles::kSpeciesCount> species{};
  std::int64_t total = 0;
};
GlobalCount global_count(const particles::Particles& local, MPI_Comm comm);

/// The IDs a check expects: first, first + 1, ..., first + count - 1, each exactly once over all
/// species and ranks (the generators number 1..N).
struct IdRange {
  std::uint64_t first = 1;
  std::uint64_t count = 0;
};

/// The outcome of an ID check, the same on every rank.
struct IdCheck {
  std::int64_t total = 0;       ///< particles held over all ranks and species
  std::int64_t duplicated = 0;  ///< IDs held more than once
  std::int64_t missing = 0;     ///< IDs of the expected range held nowhere
  std::int64_t unexpected = 0;  ///< IDs outside the expected range
  std::string message;          ///< empty when ok; else names the smallest offending ID and its ranks
  bool ok() const { return message.empty(); }
};

/// ParticleIDs unique over all species and ranks (and, with `expected`, exactly that range),
/// without gathering: each rank sends every ID to rank ID % ranks, which sorts what it gets and
/// finds the duplicates (and the missing IDs of its residue class). A duplicate is named with
/// the ranks, species and local indices of two holders.
IdCheck check_ids(const particles::Particles& local, MPI_Comm comm,
                  std::optional<IdRange> expected = std::nullopt);
/// check_ids, throwing ExchangeError with its message on every rank when not ok.
void check_unique_ids(const particles::Particles& local, MPI_Comm comm,
                      std::optional<IdRange> expected = std::nullopt);

/// Sums that are bitwise the same on 1 and N ranks. `per_top_cell` holds `quantities` values per
/// top cell (cell-major: cell c's values at [c q, c q + q)), filled by this rank for the cells it
/// owns (owner[c] == rank: e.g. the cell's partial sums over its particles in ID order); entries
/// of foreign cells are ignored. One MPI_Allgatherv brings every cell's values to every rank
/// (exact: values are copied, not added), which then adds them in cell index order from +0.
/// Returns the `quantities` sums, the same bits on every rank and for every rank count.
std::vector<double> sum_in_global_order(std::span<const double> per_top_cell, std::size_t quantities,
                                        std::span<const std::int32_t> owner, MPI_Comm comm);
double sum_in_global_order(std::span<const double> per_top_cell, std::span<const std::int32_t> owner,
                           MPI_Comm comm);

/// Every rank sends `to[r]` to rank r (to.size() == ranks; to[own rank] stays here) and returns
/// what each rank sent it, by source rank. The counts go first (MPI_Alltoall), then the bytes
/// in MPI_Alltoallv rounds of at most `max_bytes_per_message` per pair of ranks (0: as many as
/// keep every count and displacement of a round within int), so that no rank's total is
/// limited by MPI's int counts. `rounds`, when given, receives the number of rounds.
std::vector<std::vector<std::byte>> exchange_bytes(const std::vector<std::vector<std::byte>>& to, MPI_Comm comm,
                                                   std::int64_t max_bytes_per_message = 0, int* rounds = nullptr);

/// The smallest value over all ranks (e.g. the next step end on the integer time-line).
std::int64_t min_over_ranks(std::int64_t value, MPI_Comm comm);

}  // namespace banyan::domain
