#include "domain/exchange.h"

#include <algorithm>
#include <climits>
#include <cmath>
#include <cstring>
#include <limits>
#include <numeric>
#include <type_traits>
#include <sstream>

#include "base/mpi.h"
#include "space/space.h"

namespace banyan::domain {

using particles::Field;
using particles::Particles;
using particles::ParticleStore;

namespace {

int comm_rank(MPI_Comm comm) {
  int r = 0;
  MPI_Comm_rank(comm, &r);
  return r;
}
int comm_size(MPI_Comm comm) {
  int s = 1;
  MPI_Comm_size(comm, &s);
  return s;
}

std::string species_name(int s) { return "PartType" + std::to_string(s); }

/// Agrees on a failure found on some ranks (`error` non-empty there) before any of them would
/// skip a collective the others enter: every rank throws ExchangeError with the message of the
/// lowest failing rank, which names it.
void agree(const std::string& error, MPI_Comm comm) {
  const int size = comm_size(comm);
  const int first = mpi::lowest_failing_rank(!error.empty(), comm);
  if (first == size) return;
  std::string message = error;
  mpi::broadcast_string(message, first, comm);
  throw ExchangeError("rank " + std::to_string(first) + " of " + std::to_string(size) + ": " + message);
}

/// Bit f set when the store allocates field f.
std::uint64_t field_mask(const ParticleStore& store) {
  std::uint64_t m = 0;
  for (Field f : store.fields()) m |= std::uint64_t{1} << static_cast<unsigned>(f);
  return m;
}

std::string field_names(std::uint64_t mask) {
  std::string out;
  for (std::size_t f = 0; f < particles::kFieldCount; ++f)
    if (mask >> f & 1) out += (out.empty() ? "" : ", ") + std::string(particles::info(Field(f)).name);
  return out.empty() ? "none" : out;
}

/// Every rank holds the same fields per species (the stores are exchanged field by field, so a
/// difference would pair different fields' bytes): else ExchangeError on every rank, naming the
/// first rank that differs from rank 0 and the fields.
void check_field_sets(const Particles& local, MPI_Comm comm) {
  const int size = comm_size(comm);
  std::array<std::uint64_t, particles::kSpeciesCount> mine{};
  for (int s = 0; s < particles::kSpeciesCount; ++s) mine[s] = field_mask(local.species[s]);
  std::vector<std::uint64_t> all(std::size_t(size) * particles::kSpeciesCount);
  MPI_Allgather(mine.data(), particles::kSpeciesCount, MPI_UINT64_T, all.data(), particles::kSpeciesCount,
                MPI_UINT64_T, comm);
  for (int r = 1; r < size; ++r)
    for (int s = 0; s < particles::kSpeciesCount; ++s) {
      const std::uint64_t a = all[s], b = all[std::size_t(r) * particles::kSpeciesCount + s];
      if (a == b) continue;
      throw ExchangeError("particle exchange: " + species_name(s) +
                          " has different fields on rank 0 and rank " + std::to_string(r) + " of " +
                          std::to_string(size) + ": only rank 0 has {" + field_names(a & ~b) +
                          "}, only rank " + std::to_string(r) + " has {" + field_names(b & ~a) + "}");
    }
}

/// The most particles one rank sends one other in one round: within int for every count and,
/// summed over the ranks, every displacement.
std::int64_t round_limit(std::int64_t requested, int size) {
  const std::int64_t most = std::max<std::int64_t>(1, INT_MAX / std::max(1, size));
  return requested > 0 ? std::min(requested, most) : most;
}

/// Rounds needed so that no pair's count exceeds `limit` in any round (the same on every rank).
int rounds_for(std::span<const std::int64_t> send_count, std::int64_t limit, MPI_Comm comm) {
  std::int64_t most = 0;
  for (std::int64_t c : send_count) most = std::max(most, c);
  std::int64_t global = 0;
  MPI_Allreduce(&most, &global, 1, MPI_INT64_T, MPI_MAX, comm);
  const std::int64_t rounds = (global + limit - 1) / limit;
  if (rounds > INT_MAX)
    throw ExchangeError("particle exchange: " + std::to_string(rounds) + " rounds needed");
  return static_cast<int>(rounds);
}

/// Units of `unit` bytes from every rank to every rank in rounds of at most `limit` per pair:
/// round k moves units [k limit, (k + 1) limit) of each pair's sequence. `pack(d, first, n, out)`
/// writes n units of the sequence for rank d starting at `first`; `unpack(s, first, n, in)` reads
/// n units of the sequence from rank s starting at `first`.
template <class Pack, class Unpack>
void alltoallv_rounds(std::span<const std::int64_t> send_count, std::span<const std::int64_t> recv_count,
                      std::size_t unit, std::int64_t limit, int rounds, MPI_Comm comm, Pack&& pack,
                      Unpack&& unpack) {
  const int size = comm_size(comm);
  MPI_Datatype type;
  MPI_Type_contiguous(static_cast<int>(unit), MPI_BYTE, &type);
  MPI_Type_commit(&type);
  std::vector<int> sc(size), rc(size), sd(size), rd(size);
  std::vector<std::byte> sbuf, rbuf;
  for (int k = 0; k < rounds; ++k) {
    const std::int64_t first = std::int64_t(k) * limit;
    int stot = 0, rtot = 0;
    for (int r = 0; r < size; ++r) {
      sc[r] = static_cast<int>(std::clamp<std::int64_t>(send_count[r] - first, 0, limit));
      rc[r] = static_cast<int>(std::clamp<std::int64_t>(recv_count[r] - first, 0, limit));
      sd[r] = stot, rd[r] = rtot;
      stot += sc[r], rtot += rc[r];
    }
    // One byte at least: data() of an empty buffer may be null, which some MPIs refuse.
    sbuf.resize(std::max<std::size_t>(1, std::size_t(stot) * unit));
    rbuf.resize(std::max<std::size_t>(1, std::size_t(rtot) * unit));
    for (int r = 0; r < size; ++r)
      if (sc[r]) pack(r, first, std::int64_t(sc[r]), sbuf.data() + std::size_t(sd[r]) * unit);
    MPI_Alltoallv(sbuf.data(), sc.data(), sd.data(), type, rbuf.data(), rc.data(), rd.data(), type, comm);
    for (int r = 0; r < size; ++r)
      if (rc[r]) unpack(r, first, std::int64_t(rc[r]), rbuf.data() + std::size_t(rd[r]) * unit);
  }
  MPI_Type_free(&type);
}

/// Calls f(std::integral_constant<std::size_t, E>) with E = `elem` for the field types' sizes
/// (a memcpy of a size known at compile time is a move; of a run-time size, a library call).
template <class F>
void with_element_size(std::size_t elem, F&& f) {
  switch (elem) {
    case 8: return f(std::integral_constant<std::size_t, 8>{});
    case 4: return f(std::integral_constant<std::size_t, 4>{});
    case 2: return f(std::integral_constant<std::size_t, 2>{});
    case 1: return f(std::integral_constant<std::size_t, 1>{});
    default: throw std::logic_error("particle exchange: a field element of " + std::to_string(elem) + " bytes");
  }
}

/// Sorts a store by ParticleIDs (ties, which unique IDs never have, by position).
void sort_by_id(ParticleStore& store) {
  if (!store.has(Field::particle_ids) || store.size() < 2) return;
  const std::uint64_t* id = store.data<std::uint64_t>(Field::particle_ids);
  if (std::is_sorted(id, id + store.size())) return;
  std::vector<std::size_t> order(store.size());
  std::iota(order.begin(), order.end(), std::size_t{0});
  std::sort(order.begin(), order.end(),
            [id](std::size_t a, std::size_t b) { return id[a] != id[b] ? id[a] < id[b] : a < b; });
  store.permute(order);
}

}  // namespace

std::size_t TopGrid::cell_of(const std::array<double, 3>& x) const {
  std::size_t k = 0, stride = 1;
  for (int d = 0; d < 3; ++d) {
    std::size_t c = 0;
    if (d < dimension) {
      double y = x[d];
      if (periodic && !(y >= 0 && y < box[d])) {
        // Space::rebuild's wrap, to the bit.
        const double w = y - box[d] * std::floor(y / box[d]);
        y = w >= box[d] ? 0 : w;
      }
      // Space::rebuild's index: floor((x - origin) / width) clamped to [0, n) (clamped as a
      // double first, so that a huge or non-finite coordinate is no overflow).
      const double q = std::floor((y - origin[d]) / width[d]);
      c = q >= 0 ? static_cast<std::size_t>(std::min(q, double(dims[d] - 1))) : 0;
    }
    k += stride * c;
    stride *= std::size_t(dims[d]);
  }
  return k;
}

TopGrid top_grid_of(const space::Space& space) {
  if (space.top_cells().empty()) throw ExchangeError("top_grid_of: the space has not been built");
  const auto& settings = space.settings();
  const space::Cell& first = space.cells()[space.top_cells().front()];
  TopGrid g;
  g.dimension = settings.dimension;
  g.periodic = settings.periodic;
  g.box = settings.box;
  g.dims = space.top_dims();
  for (int d = 0; d < 3; ++d) {
    g.origin[d] = d < g.dimension ? first.loc[d] : 0;
    g.width[d] = d < g.dimension ? first.width[d] : 1;
  }
  return g;
}

TopGrid top_grid_of(const space::SpaceSettings& settings, const space::TopGeometry& geometry) {
  TopGrid t;
  t.dimension = settings.dimension;
  t.periodic = settings.periodic;
  t.box = settings.box;
  t.dims = geometry.dims;
  t.origin = geometry.origin;
  t.width = geometry.width;
  return t;
}

Bounds global_bounds(const Particles& local, int dimension, MPI_Comm comm) {
  constexpr double inf = std::numeric_limits<double>::infinity();
  Bounds mine{{inf, inf, inf}, {-inf, -inf, -inf}}, out = mine;
  for (const auto& store : local.species)
    for (int d = 0; d < dimension; ++d) {
      if (store.empty()) continue;
      const double* x = store.data<double>(Field::coordinates, d);
      for (std::size_t i = 0; i < store.size(); ++i) {
        mine.lo[d] = std::min(mine.lo[d], x[i]);
        mine.hi[d] = std::max(mine.hi[d], x[i]);
      }
    }
  MPI_Allreduce(mine.lo.data(), out.lo.data(), 3, MPI_DOUBLE, MPI_MIN, comm);
  MPI_Allreduce(mine.hi.data(), out.hi.data(), 3, MPI_DOUBLE, MPI_MAX, comm);
  return out;
}

Destinations owner_of_particles(const Particles& local, const TopGrid& grid,
                                std::span<const std::int32_t> owner) {
  if (owner.size() != grid.cells())
    throw ExchangeError("owner_of_particles: " + std::to_string(owner.size()) + " owners for " +
                        std::to_string(grid.cells()) + " top cells");
  Destinations out;
  for (int s = 0; s < particles::kSpeciesCount; ++s) {
    const ParticleStore& store = local.species[s];
    auto& dest = out.rank[s];
    dest.resize(store.size());
    if (store.empty()) continue;
    const double* x[3] = {store.data<double>(Field::coordinates, 0),
                          store.data<double>(Field::coordinates, 1),
                          store.data<double>(Field::coordinates, 2)};
    for (std::size_t i = 0; i < store.size(); ++i) dest[i] = owner[grid.cell_of({x[0][i], x[1][i], x[2][i]})];
  }
  return out;
}

namespace {

/// The exchange behind exchange_particles and exchange_copies: per species, entry k sends
/// particle index[k] (k itself when `index` is empty: one entry per particle) to rank[k].
/// Checked by the callers.
ExchangeReport exchange_entries(Particles& local,
                                const std::array<std::span<const std::size_t>, particles::kSpeciesCount>& index,
                                const std::array<std::span<const std::int32_t>, particles::kSpeciesCount>& ranks,
                                MPI_Comm comm, const ExchangeOptions& options) {
  const int rank = comm_rank(comm), size = comm_size(comm);
  check_field_sets(local, comm);

  if (options.pending && options.sort_by_id)
    throw ExchangeError("particle exchange: rows left apart (ExchangeOptions::pending) cannot be sorted by ID");
  const std::int64_t limit = round_limit(options.max_particles_per_message, size);
  ExchangeReport report;
  for (int s = 0; s < particles::kSpeciesCount; ++s) {
    ParticleStore& store = local.species[s];
    const auto dest = ranks[s];
    const auto which = index[s];
    const std::size_t n = store.size(), entries = dest.size();

    // Stable counting sort by destination: the sender's order within each destination.
    std::vector<std::int64_t> send_count(size, 0), recv_count(size, 0);
    for (std::size_t k = 0; k < entries; ++k) ++send_count[dest[k]];
    std::vector<std::size_t> send_start(size + 1, 0);
    for (int r = 0; r < size; ++r) send_start[r + 1] = send_start[r] + std::size_t(send_count[r]);
    std::vector<std::size_t> order(entries);
    {
      auto pos = send_start;
      for (std::size_t k = 0; k < entries; ++k) order[pos[dest[k]]++] = which.empty() ? k : which[k];
    }
    MPI_Alltoall(send_count.data(), 1, MPI_INT64_T, recv_count.data(), 1, MPI_INT64_T, comm);
    for (int r = 0; r < size; ++r) {
      if (r == rank) {
        report.kept += send_count[r];
      } else {
        report.sent += send_count[r];
        report.received += recv_count[r];
      }
    }
    // The particles that stay are copied here, not sent to this rank through MPI.
    std::vector<std::int64_t> send_mpi = send_count, recv_mpi = recv_count;
    send_mpi[rank] = recv_mpi[rank] = 0;
    const int rounds = rounds_for(send_mpi, limit, comm);
    report.rounds = std::max(report.rounds, rounds);

    // The received particles, by source rank, then in the sender's order, after the kept ones
    // (or, with options.pending, alone: the kept rows stay where they are).
    const std::span<const std::size_t> kept(order.data() + send_start[rank], std::size_t(send_count[rank]));
    const std::size_t kept_here = options.pending ? 0 : kept.size();
    std::vector<std::size_t> at(size, 0);  // where rank r's rows start in `next`: the kept first
    std::size_t rows = kept_here;
    for (int r = 0; r < size; ++r)
      if (r != rank) at[r] = rows, rows += std::size_t(recv_count[r]);
    ParticleStore next(static_cast<particles::Species>(s), store.fields());
    next.resize_for_overwrite(rows);  // every row of every field is written below
    // Fields in registry order: the same sequence of collectives on every rank whatever order
    // each store lists its fields in.
    for (std::size_t fi = 0; fi < particles::kFieldCount; ++fi) {
      const Field f = Field(fi);
      if (!store.has(f)) continue;
      const auto& info = particles::info(f);
      const std::size_t elem = particles::size_of(info.type), comps = info.components, unit = elem * comps;
      const std::byte* src = store.bytes(f).data();
      std::byte* dst = next.bytes(f).data();
      // On the wire a particle's components are adjacent (one unit per particle); in the
      // stores each component is its own array.
      // The particles that stay: gathered into their place, component by component.
      if (kept_here)
        for (std::size_t c = 0; c < comps; ++c)
          particles::gather(dst + c * rows * elem, src + c * n * elem, kept, elem);
      with_element_size(elem, [&](auto size) {
        constexpr std::size_t E = decltype(size)::value;
        alltoallv_rounds(
            send_mpi, recv_mpi, unit, limit, rounds, comm,
            [&](int r, std::int64_t first, std::int64_t count, std::byte* out) {
              const std::size_t* idx = order.data() + send_start[r] + std::size_t(first);
              for (std::int64_t j = 0; j < count; ++j)
                for (std::size_t c = 0; c < comps; ++c)
                  std::memcpy(out + (std::size_t(j) * comps + c) * E, src + (c * n + idx[j]) * E, E);
            },
            [&](int r, std::int64_t first, std::int64_t count, const std::byte* in) {
              const std::size_t base = at[r] + std::size_t(first);
              for (std::int64_t j = 0; j < count; ++j)
                for (std::size_t c = 0; c < comps; ++c)
                  std::memcpy(dst + (c * rows + base + std::size_t(j)) * E, in + (std::size_t(j) * comps + c) * E, E);
            });
      });
    }
    // Sorted by ID: the arrival order (by source rank) depends on how many ranks there are and
    // which held what, and the space's sort into cells is stable, so within a cell the order
    // would too, and with it every sum over a cell's particles. A global order makes 1 rank and
    // N ranks hold each cell's particles in the same order, the condition for bitwise identical
    // results; ParticleIDs are unique, so sorting by them gives one.
    if (options.sort_by_id) sort_by_id(next);
    if (options.pending) {
      options.pending->kept[s].assign(kept.begin(), kept.end());
      options.pending->arrivals.species[s] = std::move(next);
    } else {
      store = std::move(next);
    }
  }
  return report;
}

}  // namespace

ExchangeReport exchange_particles(Particles& local, const Destinations& destinations, MPI_Comm comm,
                                  const ExchangeOptions& options) {
  const int size = comm_size(comm);
  std::string error;
  for (int s = 0; s < particles::kSpeciesCount && error.empty(); ++s) {
    const auto& dest = destinations.rank[s];
    if (dest.size() != local.species[s].size()) {
      error = "particle exchange: " + std::to_string(dest.size()) + " destinations for " +
              std::to_string(local.species[s].size()) + " " + species_name(s) + " particles";
      break;
    }
    for (std::size_t i = 0; i < dest.size(); ++i)
      if (dest[i] < 0 || dest[i] >= size) {
        error = "particle exchange: " + species_name(s) + " particle " + std::to_string(i) +
                " has destination " + std::to_string(dest[i]) + ", not a rank of " + std::to_string(size);
        break;
      }
  }
  agree(error, comm);
  std::array<std::span<const std::int32_t>, particles::kSpeciesCount> ranks;
  for (int s = 0; s < particles::kSpeciesCount; ++s) ranks[s] = destinations.rank[s];
  return exchange_entries(local, {}, ranks, comm, options);
}

ExchangeReport exchange_copies(Particles& local, const Copies& copies, MPI_Comm comm, const ExchangeOptions& options) {
  const int size = comm_size(comm);
  std::string error;
  for (int s = 0; s < particles::kSpeciesCount && error.empty(); ++s) {
    const auto& index = copies.index[s];
    const auto& dest = copies.rank[s];
    if (index.size() != dest.size()) {
      error = "particle copies: " + std::to_string(index.size()) + " particles for " + std::to_string(dest.size()) +
              " destinations of " + species_name(s);
      break;
    }
    for (std::size_t k = 0; k < dest.size(); ++k)
      if (index[k] >= local.species[s].size() || dest[k] < 0 || dest[k] >= size) {
        error = "particle copies: " + species_name(s) + " entry " + std::to_string(k) + " sends particle " +
                std::to_string(index[k]) + " of " + std::to_string(local.species[s].size()) + " to " +
                std::to_string(dest[k]) + ", not a rank of " + std::to_string(size);
        break;
      }
  }
  // What each rank did not send this one must be what this one keeps of that rank's (every
  // rank takes part in the check when one does, so that none waits alone).
  int checking = !copies.not_sent.empty() || !copies.kept_from.empty();
  MPI_Allreduce(MPI_IN_PLACE, &checking, 1, MPI_INT, MPI_MAX, comm);
  if (checking) {
    const bool sized = copies.not_sent.size() == std::size_t(size) && copies.kept_from.size() == std::size_t(size);
    std::vector<std::int64_t> not_sent(std::size_t(size), 0), expected(std::size_t(size), 0);
    if (sized)
      not_sent = copies.not_sent;
    else if (error.empty())
      error = "particle copies: kept copies counted for " + std::to_string(copies.not_sent.size()) + " and " +
              std::to_string(copies.kept_from.size()) + " ranks of " + std::to_string(size);
    MPI_Alltoall(not_sent.data(), 1, MPI_INT64_T, expected.data(), 1, MPI_INT64_T, comm);
    for (int r = 0; r < size && sized && error.empty(); ++r)
      if (expected[std::size_t(r)] != copies.kept_from[std::size_t(r)])
        error = "particle copies: rank " + std::to_string(r) + " did not send " + std::to_string(expected[std::size_t(r)]) +
                " copies for this rank to keep, and it keeps " + std::to_string(copies.kept_from[std::size_t(r)]);
  }
  agree(error, comm);
  std::array<std::span<const std::size_t>, particles::kSpeciesCount> index;
  std::array<std::span<const std::int32_t>, particles::kSpeciesCount> ranks;
  for (int s = 0; s < particles::kSpeciesCount; ++s) index[s] = copies.index[s], ranks[s] = copies.rank[s];
  return exchange_entries(local, index, ranks, comm, options);
}

SlabRange slab_range(std::uint64_t n, int rank, int size) {
  using u128 = unsigned __int128;
  const auto at = [&](int r) { return static_cast<std::uint64_t>(u128(n) * u128(r) / u128(size)); };
  return {at(rank), at(rank + 1) - at(rank)};
}

Particles slab_of(const Particles& all, int rank, int size) {
  Particles out;
  for (int s = 0; s < particles::kSpeciesCount; ++s) {
    const ParticleStore& store = all.species[s];
    const SlabRange range = slab_range(store.size(), rank, size);
    ParticleStore part(static_cast<particles::Species>(s), store.fields());
    part.resize(range.count);
    for (Field f : store.fields()) {
      const auto& info = particles::info(f);
      const std::size_t elem = particles::size_of(info.type);
      for (int c = 0; c < info.components; ++c)
        if (range.count)
          std::memcpy(part.bytes(f).data() + c * range.count * elem,
                      store.bytes(f).data() + (c * store.size() + range.first) * elem, range.count * elem);
    }
    out.species[s] = std::move(part);
  }
  return out;
}

Particles distribute_initial_conditions(Particles held, const TopGrid& grid,
                                        std::span<const std::int32_t> owner, MPI_Comm comm,
                                        const ExchangeOptions& options) {
  std::string error;
  Destinations dest;
  try {
    dest = owner_of_particles(held, grid, owner);
  } catch (const ExchangeError& e) {
    error = e.what();
  }
  agree(error, comm);
  exchange_particles(held, dest, comm, options);
  return held;
}

GlobalCount global_count(const Particles& local, MPI_Comm comm) {
  std::array<std::int64_t, particles::kSpeciesCount> mine{};
  for (int s = 0; s < particles::kSpeciesCount; ++s)
    mine[s] = static_cast<std::int64_t>(local.species[s].size());
  GlobalCount out;
  MPI_Allreduce(mine.data(), out.species.data(), particles::kSpeciesCount, MPI_INT64_T, MPI_SUM, comm);
  for (std::int64_t c : out.species) out.total += c;
  return out;
}

IdCheck check_ids(const Particles& local, MPI_Comm comm, std::optional<IdRange> expected) {
  const int rank = comm_rank(comm), size = comm_size(comm);
  // What each rank sends: (ID, species << 56 | local index), to rank ID % size.
  struct Entry {
    std::uint64_t id, where;
  };
  std::vector<Entry> entries;
  for (int s = 0; s < particles::kSpeciesCount; ++s) {
    const ParticleStore& store = local.species[s];
    if (store.empty() || !store.has(Field::particle_ids)) continue;
    const std::uint64_t* id = store.data<std::uint64_t>(Field::particle_ids);
    for (std::size_t i = 0; i < store.size(); ++i) entries.push_back({id[i], std::uint64_t(s) << 56 | i});
  }
  std::vector<std::int64_t> send_count(size, 0), recv_count(size, 0);
  for (const Entry& e : entries) ++send_count[e.id % std::uint64_t(size)];
  std::vector<std::size_t> send_start(size + 1, 0);
  for (int r = 0; r < size; ++r) send_start[r + 1] = send_start[r] + std::size_t(send_count[r]);
  std::vector<Entry> sorted(entries.size());
  {
    auto pos = send_start;
    for (const Entry& e : entries) sorted[pos[e.id % std::uint64_t(size)]++] = e;
  }
  MPI_Alltoall(send_count.data(), 1, MPI_INT64_T, recv_count.data(), 1, MPI_INT64_T, comm);
  std::vector<std::size_t> recv_start(size + 1, 0);
  for (int r = 0; r < size; ++r) recv_start[r + 1] = recv_start[r] + std::size_t(recv_count[r]);
  struct Held {
    std::uint64_t id, where;
    int rank;
  };
  std::vector<Held> held(recv_start[size]);
  const std::int64_t limit = round_limit(0, size);
  alltoallv_rounds(
      send_count, recv_count, sizeof(Entry), limit, rounds_for(send_count, limit, comm), comm,
      [&](int r, std::int64_t first, std::int64_t count, std::byte* out) {
        std::memcpy(out, sorted.data() + send_start[r] + std::size_t(first),
                    std::size_t(count) * sizeof(Entry));
      },
      [&](int r, std::int64_t first, std::int64_t count, const std::byte* in) {
        for (std::int64_t j = 0; j < count; ++j) {
          Entry e;
          std::memcpy(&e, in + std::size_t(j) * sizeof(Entry), sizeof(Entry));
          held[recv_start[r] + std::size_t(first + j)] = {e.id, e.where, r};
        }
      });
  std::sort(held.begin(), held.end(), [](const Held& a, const Held& b) {
    return a.id != b.id ? a.id < b.id : a.rank != b.rank ? a.rank < b.rank : a.where < b.where;
  });

  const auto holder = [](const Held& h) {
    return "rank " + std::to_string(h.rank) + " (" + species_name(int(h.where >> 56)) + " particle " +
           std::to_string(h.where & ((std::uint64_t{1} << 56) - 1)) + ")";
  };
  // This rank's residue class: counts and the smallest offending ID with what to say about it.
  std::array<std::int64_t, 4> counts{std::int64_t(entries.size()), 0, 0,
                                     0};  // total, dup, missing, unexpected
  constexpr std::uint64_t kNone = std::numeric_limits<std::uint64_t>::max();
  std::uint64_t worst = kNone;
  std::string said;
  const auto note = [&](std::uint64_t id, const std::string& text) {
    if (id < worst || worst == kNone) worst = id, said = text;
  };
  const std::uint64_t lo = expected ? expected->first : 0,
                      hi = expected ? expected->first + expected->count : 0;
  for (std::size_t i = 0; i < held.size();) {
    std::size_t j = i + 1;
    while (j < held.size() && held[j].id == held[i].id) ++j;
    if (j - i > 1) {
      ++counts[1];
      note(held[i].id, "ID " + std::to_string(held[i].id) + " is held " + std::to_string(j - i) +
                           " times: by " + holder(held[i]) + " and " + holder(held[i + 1]));
    }
    if (expected && (held[i].id < lo || held[i].id >= hi)) {
      ++counts[3];
      note(held[i].id, "ID " + std::to_string(held[i].id) + " is outside the expected " + std::to_string(lo) +
                           ".." + std::to_string(hi - 1) + ": held by " + holder(held[i]));
    }
    i = j;
  }
  if (expected && expected->count > 0) {
    // The expected IDs of this residue class, walked against the sorted received ones.
    const std::uint64_t P = std::uint64_t(size), r = std::uint64_t(rank);
    std::size_t k = 0;
    for (std::uint64_t id = lo + (r + P - lo % P) % P; id < hi;) {
      while (k < held.size() && held[k].id < id) ++k;
      if (!(k < held.size() && held[k].id == id) && counts[2]++ == 0)
        note(id, "ID " + std::to_string(id) + " is held by no rank");
      if (hi - id <= P) break;  // the next would pass hi (or overflow)
      id += P;
    }
  }

  std::array<std::int64_t, 4> global{};
  MPI_Allreduce(counts.data(), global.data(), 4, MPI_INT64_T, MPI_SUM, comm);
  std::uint64_t first_worst = kNone;
  MPI_Allreduce(&worst, &first_worst, 1, MPI_UINT64_T, MPI_MIN, comm);
  IdCheck out;
  out.total = global[0], out.duplicated = global[1], out.missing = global[2], out.unexpected = global[3];
  if (first_worst == kNone) return out;
  // The rank that checked the smallest offending ID says what it is: the same message on any
  // number of ranks.
  const int speaker = static_cast<int>(first_worst % std::uint64_t(size));
  mpi::broadcast_string(said, speaker, comm);
  std::ostringstream os;
  os << "ParticleIDs not unique: " << out.duplicated << " duplicated, ";
  if (expected)
    os << out.missing << " missing and " << out.unexpected << " unexpected (expected " << lo << ".." << hi - 1
       << "), ";
  os << out.total << " particles held; " << said;
  out.message = os.str();
  return out;
}

void check_unique_ids(const Particles& local, MPI_Comm comm, std::optional<IdRange> expected) {
  const IdCheck c = check_ids(local, comm, expected);
  if (!c.ok()) throw ExchangeError(c.message);
}

std::vector<double> sum_in_global_order(std::span<const double> per_top_cell, std::size_t quantities,
                                        std::span<const std::int32_t> owner, MPI_Comm comm) {
  const int rank = comm_rank(comm), size = comm_size(comm);
  // Same sizes and owners on every rank, so these throw on all or none.
  if (quantities == 0 || per_top_cell.size() != owner.size() * quantities)
    throw ExchangeError("sum_in_global_order: " + std::to_string(per_top_cell.size()) + " values for " +
                        std::to_string(owner.size()) + " top cells of " + std::to_string(quantities) +
                        " quantities");
  if (owner.size() * quantities > std::size_t(INT_MAX))
    throw ExchangeError("sum_in_global_order: " + std::to_string(owner.size() * quantities) +
                        " values exceed an MPI count");
  std::vector<int> counts(size, 0), displs(size, 0);
  for (std::size_t c = 0; c < owner.size(); ++c) {
    if (owner[c] < 0 || owner[c] >= size)
      throw ExchangeError("sum_in_global_order: top cell " + std::to_string(c) + " has owner " +
                          std::to_string(owner[c]) + ", not a rank of " + std::to_string(size));
    counts[owner[c]] += static_cast<int>(quantities);
  }
  for (int r = 1; r < size; ++r) displs[r] = displs[r - 1] + counts[r - 1];
  std::vector<double> mine;
  mine.reserve(std::size_t(counts[rank]) + 1);
  for (std::size_t c = 0; c < owner.size(); ++c)
    if (owner[c] == rank)
      mine.insert(mine.end(), per_top_cell.begin() + c * quantities,
                  per_top_cell.begin() + (c + 1) * quantities);
  std::vector<double> gathered(owner.size() * quantities + 1);
  MPI_Allgatherv(mine.data(), counts[rank], MPI_DOUBLE, gathered.data(), counts.data(), displs.data(),
                 MPI_DOUBLE, comm);
  // Copies, not an MPI_SUM of vectors padded with zeros: exact for every value (a -0 plus the
  // padding's +0 would be +0) whatever order the MPI library reduces in. Back into cell order
  // (rank r's block lists its cells in cell order), then the sums in cell order.
  std::vector<std::size_t> next(size);
  for (int r = 0; r < size; ++r) next[r] = std::size_t(displs[r]);
  std::vector<double> sums(quantities, 0.0);
  for (std::size_t c = 0; c < owner.size(); ++c) {
    const double* v = gathered.data() + next[owner[c]];
    next[owner[c]] += quantities;
    for (std::size_t q = 0; q < quantities; ++q) sums[q] += v[q];
  }
  return sums;
}

double sum_in_global_order(std::span<const double> per_top_cell, std::span<const std::int32_t> owner,
                           MPI_Comm comm) {
  return sum_in_global_order(per_top_cell, 1, owner, comm)[0];
}

std::vector<std::vector<std::byte>> exchange_bytes(const std::vector<std::vector<std::byte>>& to, MPI_Comm comm,
                                                   std::int64_t max_bytes_per_message, int* rounds) {
  const int size = comm_size(comm);
  if (to.size() != std::size_t(size))
    throw ExchangeError("exchange_bytes: " + std::to_string(to.size()) + " streams for " + std::to_string(size) +
                        " ranks");
  std::vector<std::int64_t> send_count(static_cast<std::size_t>(size)), recv_count(static_cast<std::size_t>(size));
  for (int r = 0; r < size; ++r) send_count[std::size_t(r)] = std::int64_t(to[std::size_t(r)].size());
  MPI_Alltoall(send_count.data(), 1, MPI_INT64_T, recv_count.data(), 1, MPI_INT64_T, comm);
  std::vector<std::vector<std::byte>> from(static_cast<std::size_t>(size));
  for (int r = 0; r < size; ++r) from[std::size_t(r)].resize(std::size_t(recv_count[std::size_t(r)]));
  const std::int64_t limit = round_limit(max_bytes_per_message, size);
  const int n = rounds_for(send_count, limit, comm);
  alltoallv_rounds(
      send_count, recv_count, 1, limit, n, comm,
      [&](int d, std::int64_t first, std::int64_t count, std::byte* out) {
        std::memcpy(out, to[std::size_t(d)].data() + first, std::size_t(count));
      },
      [&](int s, std::int64_t first, std::int64_t count, const std::byte* in) {
        std::memcpy(from[std::size_t(s)].data() + first, in, std::size_t(count));
      });
  if (rounds) *rounds = n;
  return from;
}

std::int64_t min_over_ranks(std::int64_t value, MPI_Comm comm) {
  std::int64_t out = value;
  MPI_Allreduce(&value, &out, 1, MPI_INT64_T, MPI_MIN, comm);
  return out;
}

}  // namespace banyan::domain
