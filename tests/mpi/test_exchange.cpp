// The particle distribution and migration layer (src/domain/exchange.h) under mpirun on 1, 2 and
// 3 ranks: every rank builds the same particles with a deterministic generator, keeps its slab,
// and the exchange must give every rank exactly the particles of its top cells, sorted by ID,
// every byte of every field equal to the one-rank set; after many migrations too. The checks
// that compare with the one-rank set run on every rank against that set, built locally, so
// nothing needs gathering.
#define BOOST_TEST_MODULE mpi_exchange
#define BOOST_TEST_NO_MAIN
#include <mpi.h>

#include <algorithm>
#include <bit>
#include <boost/test/unit_test.hpp>
#include <cmath>
#include <cstring>
#include <iomanip>
#include <iostream>
#include <limits>
#include <map>
#include <tuple>
#include <numeric>
#include <sstream>
#include <string>
#include <vector>

#include "domain/cell_packets.h"
#include "domain/exchange.h"
#include "domain/messages.h"
#include "domain/proxy.h"
#include "domain/top_exchange.h"
#include "ics/generators.h"
#include "scene/parameters.h"
#include "space/space.h"
#include "support/mpi_test.h"

using namespace banyan;
using namespace banyan::testing::mpi_test;
using namespace banyan::domain;
using particles::Field;
using particles::Particles;
using particles::ParticleStore;

namespace {

/// Sets the message piece size back to what it was when the test that changed it ends.
struct PieceSizeRestored {
  std::size_t bytes = message_piece_bytes();
  ~PieceSizeRestored() { set_message_piece_bytes(bytes); }
};

std::string on_rank() {
  return " (rank " + std::to_string(my_rank()) + " of " + std::to_string(ranks()) + ")";
}
std::string sci(double x) {
  std::ostringstream os;
  os << std::setprecision(3) << x;
  return os.str();
}

/// `n` collisionless particles uniform in [lo, lo + side)^3 with IDs first_id, first_id + 1, ...
void add_collisionless(Particles& p, std::size_t n, double lo, double side, std::uint64_t first_id) {
  ParticleStore& s = p.collisionless();
  s.resize(n);
  for (std::size_t i = 0; i < n; ++i) {
    for (int d = 0; d < 3; ++d)
      s.data<double>(Field::coordinates, d)[i] = lo + side * double(mix(i * 3 + d) >> 11) * 0x1p-53;
    s.data<double>(Field::masses)[i] = 1.0 / double(n);
    s.data<std::uint64_t>(Field::particle_ids)[i] = first_id + i;
  }
}

/// The periodic lattice scene: 24^3 gas on a cubic lattice in the unit box and 3000 collisionless
/// particles, IDs 1..16824 over both species.
Particles lattice_scene() {
  Particles p = generate("uniform", {"InitialConditions:n:24", "InitialConditions:lattice:cubic"});
  add_collisionless(p, 3000, 0, 1, p.gas().size() + 1);
  for (auto& s : p.species) fill_other_fields(s);
  return p;
}

/// The Evrard sphere, 5000 gas particles (open box).
Particles evrard_scene() {
  Particles p = generate("evrard", {"InitialConditions:n:5000"});
  for (auto& s : p.species) fill_other_fields(s);
  return p;
}

std::uint64_t id_count(const Particles& p) { return p.total(); }

/// The space settings of these tests (3D, leaves of at most 20, at most 8 top cells a side).
space::SpaceSettings test_settings(bool periodic) {
  space::SpaceSettings st;
  st.dimension = 3;
  st.periodic = periodic;
  st.cell_split_size = 20;
  st.max_top_cells = 8;
  return st;
}

/// The top grid a space builds on the full set, and whether TopGrid::cell_of puts every particle
/// where the space did.
TopGrid grid_of(Particles copy, bool periodic) {
  const space::SpaceSettings st = test_settings(periodic);
  space::Space space(st);
  space.rebuild(copy, 0.0);
  const TopGrid grid = top_grid_of(space);
  std::size_t wrong = 0;
  for (std::size_t t = 0; t < space.top_cells().size(); ++t) {
    const space::Cell& c = space.cells()[space.top_cells()[t]];
    for (int s = 0; s < particles::kSpeciesCount; ++s)
      for (std::size_t i = c.first[s]; i < c.first[s] + c.count[s]; ++i)
        if (grid.cell_of(position(copy.species[s], i)) != t) ++wrong;
  }
  BOOST_TEST(wrong == 0u, "particles TopGrid::cell_of puts outside the space's top cell");
  return grid;
}

/// Owner rules (domain::partition has not landed): slabs of x columns, and a scatter of cells
/// over the ranks (every rank's cells spread through the box: most particles migrate).
std::vector<std::int32_t> slab_owner(const TopGrid& g, int nparts) {
  std::vector<std::int32_t> owner(g.cells());
  for (std::size_t c = 0; c < owner.size(); ++c)
    owner[c] = std::int32_t(std::int64_t(c % g.dims[0]) * nparts / g.dims[0]);
  return owner;
}
std::vector<std::int32_t> scattered_owner(const TopGrid& g, int nparts, std::uint64_t salt) {
  std::vector<std::int32_t> owner(g.cells());
  for (std::size_t c = 0; c < owner.size(); ++c)
    owner[c] = std::int32_t(mix(c + 1000 * salt) % std::uint64_t(nparts));
  return owner;
}

/// Store of particles `index` of `s`, in that order.
ParticleStore gather(const ParticleStore& s, const std::vector<std::size_t>& index) {
  ParticleStore out(s.species(), s.fields());
  out.resize(index.size());
  for (Field f : s.fields()) {
    const auto& info = particles::info(f);
    const std::size_t elem = particles::size_of(info.type);
    for (int c = 0; c < info.components; ++c)
      for (std::size_t k = 0; k < index.size(); ++k)
        std::memcpy(out.bytes(f).data() + (c * index.size() + k) * elem,
                    s.bytes(f).data() + (c * s.size() + index[k]) * elem, elem);
  }
  return out;
}

/// What `rank` must hold: the particles of the full set in the top cells it owns, sorted by ID.
Particles expected_on(const Particles& full, const TopGrid& grid, const std::vector<std::int32_t>& owner,
                      int rank) {
  Particles out;
  for (int s = 0; s < particles::kSpeciesCount; ++s) {
    const ParticleStore& st = full.species[s];
    std::vector<std::size_t> index;
    for (std::size_t i = 0; i < st.size(); ++i)
      if (owner[grid.cell_of(position(st, i))] == rank) index.push_back(i);
    std::sort(index.begin(), index.end(),
              [&](std::size_t a, std::size_t b) { return ids(st)[a] < ids(st)[b]; });
    out.species[s] = gather(st, index);
  }
  return out;
}

/// Empty text when the two sets hold the same particles in the same order, every byte of every
/// field equal; else what differs first.
std::string difference(const Particles& a, const Particles& b) {
  for (int s = 0; s < particles::kSpeciesCount; ++s) {
    const ParticleStore &x = a.species[s], &y = b.species[s];
    const std::string sp = "PartType" + std::to_string(s);
    if (x.size() != y.size())
      return sp + ": " + std::to_string(x.size()) + " particles, expected " + std::to_string(y.size());
    if (x.fields() != y.fields()) return sp + ": different fields";
    for (Field f : x.fields())
      if (x.size() && std::memcmp(x.bytes(f).data(), y.bytes(f).data(), x.bytes(f).size()) != 0)
        return sp + ": field " + std::string(particles::info(f).name) + " differs";
  }
  return {};
}

/// Local particles outside the top cells this rank owns.
std::size_t misplaced(const Particles& p, const TopGrid& grid, const std::vector<std::int32_t>& owner) {
  std::size_t n = 0;
  for (const auto& s : p.species)
    for (std::size_t i = 0; i < s.size(); ++i)
      if (owner[grid.cell_of(position(s, i))] != my_rank()) ++n;
  return n;
}

/// The checks every distribution passes, on every rank.
void check_distribution(const Particles& local, const Particles& full, const TopGrid& grid,
                        const std::vector<std::int32_t>& owner, const std::string& what) {
  const GlobalCount count = global_count(local, world());
  BOOST_TEST(count.total == std::int64_t(full.total()), what);
  for (int s = 0; s < particles::kSpeciesCount; ++s)
    BOOST_TEST(count.species[s] == std::int64_t(full.species[s].size()), what);
  const IdCheck idc = check_ids(local, world(), IdRange{1, id_count(full)});
  BOOST_TEST(idc.ok(), what << ": " << idc.message);
  BOOST_TEST(idc.total == std::int64_t(full.total()));
  BOOST_TEST(misplaced(local, grid, owner) == 0u, what << on_rank());
  const std::string diff = difference(local, expected_on(full, grid, owner, my_rank()));
  BOOST_TEST(diff.empty(), what << on_rank() << ": " << diff);
}

/// Per top cell, `q` quantities summed over the local particles of the cells this rank owns in
/// store order (gas, then collisionless; each by ID after an exchange): m |x|^2, m v_x + u, and
/// m 10^(8 sin id), whose 16 decades make the result depend on the order of the additions.
constexpr std::size_t kQuantities = 3;
std::vector<double> per_cell_sums(const Particles& p, const TopGrid& grid) {
  std::vector<double> v(grid.cells() * kQuantities, 0.0);
  for (const auto& s : p.species)
    for (std::size_t i = 0; i < s.size(); ++i) {
      const auto x = position(s, i);
      const double m = s.data<double>(Field::masses)[i];
      double* out = v.data() + grid.cell_of(x) * kQuantities;
      out[0] += m * (x[0] * x[0] + x[1] * x[1] + x[2] * x[2]);
      out[1] += m * s.data<double>(Field::velocities, 0)[i] +
                (s.has(Field::internal_energy) ? s.data<double>(Field::internal_energy)[i] : 0);
      out[2] += m * std::pow(10.0, 8 * std::sin(double(ids(s)[i])));
    }
  return v;
}

/// The serial value: the full set sorted by ID, per-cell sums, then the cells in index order.
std::vector<double> serial_sums(const Particles& full, const TopGrid& grid) {
  const std::vector<std::int32_t> everything(grid.cells(), 0);
  const std::vector<double> v = per_cell_sums(expected_on(full, grid, everything, 0), grid);
  std::vector<double> out(kQuantities, 0.0);
  for (std::size_t c = 0; c < grid.cells(); ++c)
    for (std::size_t q = 0; q < kQuantities; ++q) out[q] += v[c * kQuantities + q];
  return out;
}

/// One drift of the bulk flow through the periodic unit box: a displacement that varies with
/// position (a shear on a uniform flow), wrapped; and u raised, so that values change too.
void flow(Particles& p, int round) {
  constexpr double L = 1, two_pi = 6.283185307179586;
  for (auto& s : p.species) {
    double* x[3] = {s.data<double>(Field::coordinates, 0), s.data<double>(Field::coordinates, 1),
                    s.data<double>(Field::coordinates, 2)};
    for (std::size_t i = 0; i < s.size(); ++i) {
      const double d[3] = {0.173 + 0.05 * std::sin(two_pi * x[1][i] + round), 0.091,
                           0.047 + 0.02 * std::cos(two_pi * x[0][i])};
      for (int k = 0; k < 3; ++k) {
        double y = x[k][i] + d[k];
        if (y >= L) y -= L;
        x[k][i] = y;
      }
    }
    if (s.has(Field::internal_energy))
      for (std::size_t i = 0; i < s.size(); ++i) s.data<double>(Field::internal_energy)[i] += 1;
  }
}

/// One step of the collapse: every position pulled towards `centre` by a factor 0.7.
void collapse(Particles& p, const std::array<double, 3>& centre) {
  for (auto& s : p.species)
    for (int k = 0; k < 3; ++k) {
      double* x = s.data<double>(Field::coordinates, k);
      for (std::size_t i = 0; i < s.size(); ++i) x[i] = centre[k] + 0.7 * (x[i] - centre[k]);
    }
}

/// Top cells holding particles, over all ranks.
std::int64_t occupied_cells(const Particles& p, const TopGrid& grid) {
  std::vector<int> mine(grid.cells(), 0), all(grid.cells(), 0);
  for (const auto& s : p.species)
    for (std::size_t i = 0; i < s.size(); ++i) mine[grid.cell_of(position(s, i))] = 1;
  MPI_Allreduce(mine.data(), all.data(), int(grid.cells()), MPI_INT, MPI_MAX, world());
  return std::accumulate(all.begin(), all.end(), std::int64_t{0});
}

}  // namespace

// (a) The first distribution: slabs of the generator's order to the owners of the top cells.
BOOST_AUTO_TEST_CASE(distribution_of_a_lattice_and_an_evrard_sphere) {
  struct Case {
    std::string name;
    Particles full;
    bool periodic;
  };
  Case cases[] = {{"lattice", lattice_scene(), true}, {"evrard", evrard_scene(), false}};
  for (Case& c : cases) {
    const double t0 = MPI_Wtime();
    const TopGrid grid = grid_of(c.full, c.periodic);
    for (const auto& owner : {slab_owner(grid, ranks()), scattered_owner(grid, ranks(), 1)}) {
      Particles slab = slab_of(c.full, my_rank(), ranks());
      BOOST_TEST(global_count(slab, world()).total == std::int64_t(c.full.total()));
      const Particles local = distribute_initial_conditions(std::move(slab), grid, owner, world());
      check_distribution(local, c.full, grid, owner, c.name);
    }
    say(c.name + ": " + std::to_string(c.full.total()) + " particles, " + std::to_string(grid.cells()) +
        " top cells, slab and scattered owners: " + std::to_string(MPI_Wtime() - t0) + " s");
  }
}

// (b) Migration: a bulk flow through the periodic box, 20 rounds of moving and re-exchanging.
BOOST_AUTO_TEST_CASE(migration_in_a_periodic_bulk_flow) {
  const double t0 = MPI_Wtime();
  Particles reference = lattice_scene();
  const TopGrid grid = grid_of(reference, true);
  const auto owner = scattered_owner(grid, ranks(), 2);
  Particles local =
      distribute_initial_conditions(slab_of(reference, my_rank(), ranks()), grid, owner, world());
  std::int64_t moved = 0;
  bool all_ok = true;
  for (int round = 0; round < 20; ++round) {
    flow(local, round);
    flow(reference, round);
    // Odd rounds in messages of at most 97 particles: many Alltoallv rounds per field.
    ExchangeOptions options;
    if (round % 2) options.max_particles_per_message = 97;
    const ExchangeReport rep =
        exchange_particles(local, owner_of_particles(local, grid, owner), world(), options);
    moved += sum_over_ranks(rep.sent);
    BOOST_TEST(sum_over_ranks(rep.sent) == sum_over_ranks(rep.received));
    if (round % 2 && ranks() > 1) BOOST_TEST(rep.rounds > 1);
    const IdCheck idc = check_ids(local, world(), IdRange{1, id_count(reference)});
    const std::string diff = difference(local, expected_on(reference, grid, owner, my_rank()));
    if (!idc.ok() || !diff.empty() || misplaced(local, grid, owner) != 0) all_ok = false;
    BOOST_TEST(idc.ok(), "round " << round << ": " << idc.message);
    BOOST_TEST(diff.empty(), "round " << round << on_rank() << ": " << diff);
  }
  BOOST_TEST(everywhere(all_ok));
  if (ranks() > 1) BOOST_TEST(moved > std::int64_t(reference.total()));
  say("bulk flow: " + std::to_string(reference.total()) + " particles, 20 rounds, " + std::to_string(moved) +
      " particle moves between ranks: " + std::to_string(MPI_Wtime() - t0) + " s");
}

// A rebuild's one exchange (domain::rebuild_copies + exchange_copies): each rank holds its own
// particles and copies of its proxy cells' particles; after each round of the bulk flow it sends
// only its own, to their cells' owners and to the ranks that hold the cells as proxies, and
// (`keep`) not to the ranks that held them as proxies before and keep their copies (the flow
// moves every copy alike, as both sides' drifts do). Afterwards it must hold exactly the
// particles of its cells and of its proxy cells (proxy_plan's `recv`), each once, every byte
// equal to the one-rank set's, and with `keep` fewer copies travel. With `every_cell` (the
// direct gravity sum), every particle on every rank.
BOOST_AUTO_TEST_CASE(a_rebuilds_one_exchange_brings_the_owned_particles_and_the_proxies) {
  for (bool every_cell : {false, true}) {
    Particles reference = lattice_scene();
    const TopGrid grid = grid_of(reference, true);
    const auto owner = scattered_owner(grid, ranks(), 3);
    const ProxyRanks proxies = proxy_ranks(grid, owner, ranks(), every_cell);
    // The same sets as every rank's plan receives.
    bool same_as_plans = true;
    for (int r = 0; r < ranks(); ++r) {
      std::vector<std::vector<int>> held_by(grid.cells());
      for (const auto& link : proxy_plan(grid, owner, r, every_cell).links)
        for (auto c : link.recv) {
          held_by[std::size_t(c)].push_back(r);
          if (owner[std::size_t(c)] != link.rank) same_as_plans = false;
        }
      for (std::size_t c = 0; c < grid.cells(); ++c) {
        const auto of = proxies.of(c);
        const bool listed = std::find(of.begin(), of.end(), r) != of.end();
        if (listed != !held_by[c].empty()) same_as_plans = false;
      }
    }
    BOOST_TEST(same_as_plans, "proxy_ranks against proxy_plan, every_cell " << every_cell);
    const auto mine = [&](const ParticleStore& st, std::size_t i) {
      const std::size_t c = grid.cell_of(position(st, i));
      const auto of = proxies.of(c);
      return owner[c] == my_rank() || std::find(of.begin(), of.end(), my_rank()) != of.end();
    };
    std::int64_t travelled[2] = {0, 0};  // copies sent to other ranks, without and with keep
    for (bool keep : {false, true}) {
      reference = lattice_scene();  // afresh for each pass
      Particles held = distribute_initial_conditions(slab_of(reference, my_rank(), ranks()), grid, owner, world());
      std::int64_t migrated = 0;
      bool all_ok = true;
      for (int round = 0; round < 6; ++round) {
        // The rows this rank owns and holds as proxies, by top cell (before the flow moves them),
        // then the flow on every copy.
        HeldBefore before;
        for (int s = 0; s < particles::kSpeciesCount; ++s)
          for (std::size_t i = 0; i < held.species[s].size(); ++i) {
            const auto t = std::int32_t(grid.cell_of(position(held.species[s], i)));
            auto& rows = owner[std::size_t(t)] == my_rank() ? before.own[s] : before.proxies[s];
            if (!rows.empty() && rows.back().last == i && rows.back().top == t) ++rows.back().last;
            else rows.push_back({i, i + 1, t});
          }
        if (keep && round > 0) before.owner = owner, before.holders = proxies;  // round 0: no proxies yet
        flow(held, round);
        flow(reference, round);
        std::int64_t moving = 0;
        const Copies copies = rebuild_copies(held, before, grid, owner, proxies, my_rank(), ranks(), &moving);
        for (int s = 0; s < particles::kSpeciesCount; ++s)
          for (auto r : copies.rank[s]) travelled[keep] += r != my_rank();
        {
          // The rows kept left in place (ExchangeOptions::pending) and gathered afterwards, in
          // the exchange's order or any other, are the rows of the exchange that joins them.
          ExchangeOptions unsorted;
          unsorted.sort_by_id = false;
          Particles joined = held, apart = held;
          exchange_copies(joined, copies, world(), unsorted);
          particles::PendingRows pending;
          unsorted.pending = &pending;
          exchange_copies(apart, copies, world(), unsorted);
          Particles reversed = apart;
          bool same = true;
          for (int s = 0; s < particles::kSpeciesCount; ++s) {
            same = same && apart.species[s].size() == held.species[s].size();  // left as it was
            std::vector<std::size_t> order(pending.size(s));
            std::iota(order.begin(), order.end(), std::size_t(0));
            apart.species[s].gather_from(pending.kept[s], pending.arrivals.species[s], order);
            std::reverse(order.begin(), order.end());
            reversed.species[s].gather_from(pending.kept[s], pending.arrivals.species[s], order);
            std::vector<std::size_t> back(order);
            reversed.species[s] = reversed.species[s].subset(back);  // reversed again
          }
          const std::string diff = difference(apart, joined), diff_reversed = difference(reversed, joined);
          BOOST_TEST(same, "round " << round << on_rank() << ": the store moved before it was gathered");
          BOOST_TEST(diff.empty(), "round " << round << on_rank() << ": " << diff);
          BOOST_TEST(diff_reversed.empty(), "round " << round << on_rank() << ", reversed: " << diff_reversed);
          if (!same || !diff.empty() || !diff_reversed.empty()) all_ok = false;
        }
        exchange_copies(held, copies, world());
        migrated += sum_over_ranks(moving);
        Particles expected;
        for (int s = 0; s < particles::kSpeciesCount; ++s) {
          const ParticleStore& st = reference.species[s];
          std::vector<std::size_t> index;
          for (std::size_t i = 0; i < st.size(); ++i)
            if (mine(st, i)) index.push_back(i);
          std::sort(index.begin(), index.end(), [&](std::size_t a, std::size_t b) { return ids(st)[a] < ids(st)[b]; });
          expected.species[s] = gather(st, index);
        }
        const std::string diff = difference(held, expected);
        if (!diff.empty()) all_ok = false;
        BOOST_TEST(diff.empty(), "round " << round << ", every_cell " << every_cell << ", keep " << keep << on_rank()
                                          << ": " << diff);
        if (every_cell) BOOST_TEST(held.total() == reference.total());
      }
      BOOST_TEST(everywhere(all_ok));
      if (ranks() > 1) BOOST_TEST(migrated > 0);
    }
    // Kept proxies do not travel again: rounds 1-5 send far fewer copies (round 0 starts
    // from the owners' particles alone, with nothing to keep).
    const std::int64_t plain = sum_over_ranks(travelled[0]), kept = sum_over_ranks(travelled[1]);
    if (ranks() > 1) BOOST_TEST(kept < plain, "copies sent " << kept << " with keep, " << plain << " without");
    say("rebuild copies to other ranks, every_cell " + std::to_string(every_cell) + ": " + std::to_string(plain) +
        " without keeping proxies, " + std::to_string(kept) + " keeping them");
  }
  // A rank that keeps a copy its owner sends as well (the two sides disagree) is refused on
  // every rank, naming both counts.
  if (ranks() > 1) {
    Particles local = slab_of(lattice_scene(), my_rank(), ranks());
    Copies odd;
    odd.not_sent.assign(std::size_t(ranks()), 0);
    odd.kept_from.assign(std::size_t(ranks()), 0);
    if (my_rank() == 1) odd.kept_from[0] = 1;  // rank 0 did not say it held one back
    std::string what;
    try {
      exchange_copies(local, odd, world());
    } catch (const ExchangeError& e) {
      what = e.what();
    }
    BOOST_TEST(everywhere(what.find("rank 1 of " + std::to_string(ranks()) +
                                    ": particle copies: rank 0 did not send 0 copies for this rank to keep, and it keeps 1") !=
                          std::string::npos),
               what);
  }
  // A copy of a particle the store does not hold is refused on every rank, naming the entry.
  Particles local = slab_of(lattice_scene(), my_rank(), ranks());
  Copies bad;
  bad.index[0] = {local.gas().size()};
  bad.rank[0] = {0};
  std::string what;
  try {
    exchange_copies(local, bad, world());
  } catch (const ExchangeError& e) {
    what = e.what();
  }
  BOOST_TEST(everywhere(what.find("rank 0 of " + std::to_string(ranks()) + ": particle copies: PartType0 entry 0 sends particle") !=
                        std::string::npos),
             what);
}

// The proxies' sync by rows (domain::RowSelection), as the engine's step end uses it: of each
// sent leaf every field of the rows it marks whole arrives, every field but the settled ones of
// the rows it marks kSettledRow (the step's active particles, whose settled fields went
// mid-step), and nothing of the others (the receiver's drift hook brings those where their
// owner's drift took them); a leaf flagged drift_here sends its state alone, and the receiver's drift hook is called for
// every leaf before its rows are written, with the owner's drift tick and whether rows follow.
// Everything else of each proxy stays as it was. Exact: the rows are copied bytes.
/// The lattice over slabs of ranks: every rank's own particles and copies of its proxies, in a
/// space built with them (as grid_of's), and the proxy plan.
struct HeldLattice {
  Particles reference = lattice_scene();
  TopGrid grid = grid_of(reference, true);
  std::vector<std::int32_t> owner = slab_owner(grid, ranks());
  Particles held;
  space::Space sp{test_settings(true)};
  ProxyPlan plan;
  HeldLattice() {
    const ProxyRanks proxies = proxy_ranks(grid, owner, ranks());
    held = distribute_initial_conditions(slab_of(reference, my_rank(), ranks()), grid, owner, world());
    HeldBefore before;
    for (int s = 0; s < particles::kSpeciesCount; ++s)
      for (std::size_t i = 0; i < held.species[s].size(); ++i) {
        const auto t = std::int32_t(grid.cell_of(position(held.species[s], i)));
        auto& rows = before.own[s];
        if (!rows.empty() && rows.back().last == i && rows.back().top == t) ++rows.back().last;
        else rows.push_back({i, i + 1, t});
      }
    exchange_copies(held, rebuild_copies(held, before, grid, owner, proxies, my_rank(), ranks()), world());
    Particles whole_set = reference;
    const space::SpaceSettings settings = test_settings(true);
    space::GridInputs inputs = space::Space(settings).grid_inputs(whole_set, 0.0);
    sp.rebuild(held, inputs, space::Ownership{my_rank(), owner, true, false}, 0);
    plan = proxy_plan(grid, owner, my_rank());
    index_proxy_cells(plan, sp);
  }
};

void check_sync_by_rows() {
  HeldLattice lattice;
  Particles& held = lattice.held;
  space::Space& sp = lattice.sp;
  const ProxyPlan& plan = lattice.plan;

  // The rule both sides know: rows of IDs divisible by 3 are marked, the leaves at every
  // fourth place of their top cell's list are drift_here.
  auto drift_here_at = [](std::size_t position) { return position % 4 == 1; };
  // IDs 0 mod 3 whole, 1 mod 3 without the settled field (the coordinates), 2 mod 3 not sent.
  auto mark_of = [](std::uint64_t id) { return id % 3 == 0 ? kWholeRow : id % 3 == 1 ? kSettledRow : std::uint8_t(0); };
  const Particles before_sync = held;
  std::array<std::vector<std::uint8_t>, particles::kSpeciesCount> marks;
  for (int s = 0; s < particles::kSpeciesCount; ++s) marks[s].assign(held.species[s].size(), 0);
  std::vector<std::uint8_t> changed(sp.cells().size(), 0), drift_here(sp.cells().size(), 0);
  std::size_t sent_leaves = 0;
  for (const auto& link : plan.links)
    for (auto t : link.send) {
      const auto& list = plan.leaves[std::size_t(t)];
      for (std::size_t k = 0; k < list.size(); ++k) {
        space::Cell& c = sp.cells()[list[k]];
        changed[std::size_t(list[k])] = 1, drift_here[std::size_t(list[k])] = drift_here_at(k);
        c.ti_drift = 7;
        ++sent_leaves;
        for (int s = 0; s < particles::kSpeciesCount; ++s) {
          auto& st = held.species[s];
          for (std::size_t i = c.first[s]; i < c.first[s] + c.count[s]; ++i) {
            marks[s][i] = mark_of(ids(st)[i]);
            for (int d = 0; d < 3; ++d) st.data<double>(Field::coordinates, d)[i] += 1e-3;
            st.data<double>(Field::masses)[i] *= 2;
          }
        }
      }
    }
  RowSelection rows;
  for (int s = 0; s < particles::kSpeciesCount; ++s) rows.whole[s] = marks[s];
  const std::vector<Field> settled = {Field::coordinates};
  rows.settled = settled;
  rows.drift_here = drift_here;
  std::vector<std::tuple<std::int32_t, std::int64_t, bool>> hooked;
  rows.drift = [&](std::int32_t leaf, std::int64_t tick, bool follow) { hooked.emplace_back(leaf, tick, follow); };
  sync_proxies(held, sp, plan, world(), changed, nullptr, {}, true, &rows);

  // Each proxy row against what its owner did to it.
  std::size_t wrong = 0, received_leaves = 0, hooks_right = 0;
  std::map<std::int32_t, std::pair<std::int64_t, bool>> hook_of;
  for (const auto& [leaf, tick, follow] : hooked) hook_of[leaf] = {tick, follow};
  for (const auto& link : plan.links)
    for (auto t : link.recv) {
      const auto& list = plan.leaves[std::size_t(t)];
      for (std::size_t k = 0; k < list.size(); ++k) {
        const space::Cell& c = sp.cells()[list[k]];
        const bool here = drift_here_at(k);
        ++received_leaves;
        const auto h = hook_of.find(list[k]);
        if (h != hook_of.end() && h->second == std::pair<std::int64_t, bool>{7, !here} && c.ti_drift == 7) ++hooks_right;
        for (int s = 0; s < particles::kSpeciesCount; ++s) {
          const auto& st = held.species[s];
          const auto& old = before_sync.species[s];
          for (std::size_t i = c.first[s]; i < c.first[s] + c.count[s]; ++i) {
            const std::uint8_t mark = here ? 0 : mark_of(ids(st)[i]);
            const bool whole = mark == kWholeRow, sent = mark != 0;
            for (int d = 0; d < 3; ++d)
              if (st.data<double>(Field::coordinates, d)[i] != old.data<double>(Field::coordinates, d)[i] + (whole ? 1e-3 : 0))
                ++wrong;
            if (st.data<double>(Field::masses)[i] != old.data<double>(Field::masses)[i] * (sent ? 2 : 1)) ++wrong;
            if (st.data<double>(Field::velocities, 0)[i] != old.data<double>(Field::velocities, 0)[i]) ++wrong;
          }
        }
      }
    }
  BOOST_TEST(wrong == 0u, wrong << " proxy values not what their owner sent" << on_rank());
  BOOST_TEST(hooks_right == received_leaves, hooks_right << " of " << received_leaves << " leaves hooked right" << on_rank());
  BOOST_TEST(hooked.size() == received_leaves, on_rank());
  if (ranks() > 1) BOOST_TEST(sum_over_ranks(std::int64_t(received_leaves)) == sum_over_ranks(std::int64_t(sent_leaves)));
  // Fewer marks than rows: refused before anything is sent, naming the species.
  if (ranks() > 1) {
    RowSelection short_marks = rows;
    short_marks.whole[0] = std::span<const std::uint8_t>(marks[0]).first(held.gas().size() / 2);
    std::string what;
    try {
      sync_proxies(held, sp, plan, world(), changed, nullptr, {}, true, &short_marks);
    } catch (const ExchangeError& e) {
      what = e.what();
    }
    BOOST_TEST(everywhere(what.find("row marks for") != std::string::npos && what.find("PartType0") != std::string::npos), what);
  }
}

BOOST_AUTO_TEST_CASE(a_sync_by_rows_sends_the_marked_rows_alone) { check_sync_by_rows(); }

// The same sync with its messages in pieces of 97 bytes (a message of 2^31 bytes or more goes in
// pieces of 1 GiB; MPI's int counts hold no more): every message of more than one piece,
// every byte where one piece would have put it.
BOOST_AUTO_TEST_CASE(a_sync_in_pieces_of_97_bytes_is_the_same) {
  const PieceSizeRestored restore;
  set_message_piece_bytes(97);
  check_sync_by_rows();
  BOOST_CHECK_THROW(set_message_piece_bytes(0), std::invalid_argument);
}

// The fields in flight (ProxyFieldsInFlight: posted, then taken as each link's message comes,
// as the force graph's receive tasks do): every proxy row takes its owner's new masses and
// nothing else changes, in messages of one piece and of many.
BOOST_AUTO_TEST_CASE(fields_in_flight_arrive_as_their_owners_sent_them_in_one_piece_or_many) {
  const PieceSizeRestored restore;
  for (const std::size_t piece : {std::size_t(1) << 30, std::size_t(61)}) {
    set_message_piece_bytes(piece);
    HeldLattice lattice;
    Particles& held = lattice.held;
    const Particles before = held;
    std::vector<std::uint8_t> changed(lattice.sp.cells().size(), 0);
    // Each owner changes the masses of the leaves it sends (every leaf of its proxies' cells).
    for (const auto& link : lattice.plan.links)
      for (auto t : link.send)
        for (auto leaf : lattice.plan.leaves[std::size_t(t)]) {
          if (changed[std::size_t(leaf)]) continue;
          changed[std::size_t(leaf)] = 1;
          const space::Cell& c = lattice.sp.cells()[leaf];
          for (int s = 0; s < particles::kSpeciesCount; ++s)
            for (std::size_t i = c.first[s]; i < c.first[s] + c.count[s]; ++i)
              held.species[s].data<double>(Field::masses)[i] = 3.0 + double(ids(held.species[s])[i]);
        }
    const std::vector<Field> fields = {Field::masses};
    ProxyFieldsInFlight flight;
    const std::size_t sent = flight.post(held, lattice.sp, lattice.plan, world(), changed, fields);
    if (ranks() > 1 && piece == 61) BOOST_TEST(sent > 10 * piece, sent << " bytes sent" << on_rank());  // many pieces
    std::vector<std::uint8_t> done(lattice.plan.links.size(), 0);
    for (std::size_t left = done.size(); left > 0;)
      for (std::size_t l = 0; l < done.size(); ++l)
        if (!done[l] && flight.try_receive(held, lattice.sp, l)) done[l] = 1, --left;
    flight.complete();
    std::size_t wrong = 0, proxies = 0;
    for (const auto& link : lattice.plan.links)
      for (auto t : link.recv)
        for (auto leaf : lattice.plan.leaves[std::size_t(t)]) {
          const space::Cell& c = lattice.sp.cells()[leaf];
          for (int s = 0; s < particles::kSpeciesCount; ++s)
            for (std::size_t i = c.first[s]; i < c.first[s] + c.count[s]; ++i, ++proxies) {
              const auto& st = held.species[s];
              wrong += st.data<double>(Field::masses)[i] != 3.0 + double(ids(st)[i]);
              for (int d = 0; d < 3; ++d)
                wrong += st.data<double>(Field::coordinates, d)[i] != before.species[s].data<double>(Field::coordinates, d)[i];
            }
        }
    BOOST_TEST(wrong == 0u, wrong << " of " << proxies << " proxy rows not as sent, pieces of " << piece << on_rank());
    if (ranks() > 1) BOOST_TEST(proxies > 0u, on_rank());
  }
}

// (b) Migration: a sphere collapsing onto its centre empties whole top cells and, with slab
// owners, whole ranks (c: the ranks whose slabs miss the centre end with no particle).
BOOST_AUTO_TEST_CASE(migration_in_a_collapsing_sphere) {
  const double t0 = MPI_Wtime();
  Particles reference = evrard_scene();
  const TopGrid grid = grid_of(reference, false);
  const auto owner = slab_owner(grid, ranks());
  std::array<double, 3> centre;
  for (int d = 0; d < 3; ++d) centre[d] = grid.origin[d] + 0.5 * grid.dims[d] * grid.width[d];
  Particles local =
      distribute_initial_conditions(slab_of(reference, my_rank(), ranks()), grid, owner, world());
  const std::int64_t occupied_before = occupied_cells(local, grid);
  bool all_ok = true;
  for (int round = 0; round < 20; ++round) {
    collapse(local, centre);
    collapse(reference, centre);
    exchange_particles(local, owner_of_particles(local, grid, owner), world());
    const IdCheck idc = check_ids(local, world(), IdRange{1, id_count(reference)});
    const std::string diff = difference(local, expected_on(reference, grid, owner, my_rank()));
    if (!idc.ok() || !diff.empty()) all_ok = false;
    BOOST_TEST(idc.ok(), "round " << round << ": " << idc.message);
    BOOST_TEST(diff.empty(), "round " << round << on_rank() << ": " << diff);
  }
  BOOST_TEST(everywhere(all_ok));
  const std::int64_t occupied_after = occupied_cells(local, grid);
  BOOST_TEST(occupied_after <= 8);
  const std::int64_t empty_ranks = sum_over_ranks(local.total() == 0 ? 1 : 0);
  if (ranks() > 1) BOOST_TEST(empty_ranks >= 1);
  say("collapse: " + std::to_string(reference.total()) + " particles, 20 rounds x0.7, occupied top cells " +
      std::to_string(occupied_before) + " -> " + std::to_string(occupied_after) + ", ranks left empty " +
      std::to_string(empty_ranks) + ": " + std::to_string(MPI_Wtime() - t0) + " s");
}

// (c) Ranks without particles: everything read on rank 0, everything owned by rank 0, nothing
// anywhere, and messages of one particle.
BOOST_AUTO_TEST_CASE(ranks_without_particles) {
  const Particles full = evrard_scene();
  const TopGrid grid = grid_of(full, false);
  const auto scattered = scattered_owner(grid, ranks(), 3);

  // All initial conditions on rank 0 (a serial reader), none elsewhere.
  Particles held = my_rank() == 0 ? slab_of(full, 0, 1) : Particles::for_modules(all_modules());
  Particles local = distribute_initial_conditions(std::move(held), grid, scattered, world());
  check_distribution(local, full, grid, scattered, "from rank 0");

  // Every cell owned by rank 0: the others end empty; then back, in messages of 101 particles.
  const std::vector<std::int32_t> on_zero(grid.cells(), 0);
  exchange_particles(local, owner_of_particles(local, grid, on_zero), world());
  BOOST_TEST((my_rank() == 0 ? local.total() == full.total() : local.total() == 0u), on_rank());
  check_distribution(local, full, grid, on_zero, "all on rank 0");
  ExchangeOptions small;
  small.max_particles_per_message = 101;
  // The rounds a field takes: the largest number of particles one rank sends to another, in
  // messages of 101 (the particles that stay are copied, not sent).
  const Destinations back = owner_of_particles(local, grid, scattered);
  std::int64_t most = 0;
  for (int s = 0; s < particles::kSpeciesCount; ++s) {
    std::vector<std::int64_t> to(std::size_t(ranks()), 0);
    for (auto r : back.rank[s]) ++to[std::size_t(r)];
    for (int r = 0; r < ranks(); ++r)
      if (r != my_rank()) most = std::max(most, to[std::size_t(r)]);
  }
  MPI_Allreduce(MPI_IN_PLACE, &most, 1, MPI_INT64_T, MPI_MAX, world());
  const ExchangeReport rep = exchange_particles(local, back, world(), small);
  BOOST_TEST(rep.rounds == int((most + 100) / 101), on_rank());
  if (ranks() > 1) BOOST_TEST(rep.rounds > 1);
  check_distribution(local, full, grid, scattered, "back from rank 0 in rounds");

  // No particle anywhere.
  Particles none = Particles::for_modules(all_modules());
  const ExchangeReport zero = exchange_particles(none, owner_of_particles(none, grid, scattered), world());
  BOOST_TEST(zero.rounds == 0);
  BOOST_TEST(global_count(none, world()).total == 0);
  BOOST_TEST(check_ids(none, world(), IdRange{1, 0}).ok());
  check_unique_ids(none, world());
}

// (c2) Bytes and cell packets (a checkpoint's top cells on their way to their new owners) in
// rounds: a large run's checkpoint sends one rank more than the 2^31 bytes one MPI call's int
// counts hold, so the streams go in rounds of a bounded size. Small bounds here make many rounds
// of the same streams; every byte must arrive once, in order, whatever the bound.
BOOST_AUTO_TEST_CASE(bytes_and_cell_packets_arrive_whole_in_rounds_of_any_size) {
  const int n = ranks(), me = my_rank();
  // Byte b of the stream from rank s to rank d, and its length: different for every pair.
  auto byte_of = [](int s, int d, std::size_t b) { return std::byte((s * 37 + d * 11 + b * 7) & 0xff); };
  auto length = [](int s, int d) { return std::size_t(100 * s + 41 * d + 3); };
  std::vector<std::vector<std::byte>> to(static_cast<std::size_t>(n));
  for (int d = 0; d < n; ++d)
    for (std::size_t b = 0; b < length(me, d); ++b) to[std::size_t(d)].push_back(byte_of(me, d, b));
  for (const std::int64_t bound : {0, 1, 5, 64}) {
    int rounds = -1;
    const auto from = exchange_bytes(to, world(), bound, &rounds);
    bool whole = from.size() == std::size_t(n);
    for (int s = 0; s < n && whole; ++s) {
      whole = from[std::size_t(s)].size() == length(s, me);
      for (std::size_t b = 0; b < from[std::size_t(s)].size() && whole; ++b)
        whole = from[std::size_t(s)][b] == byte_of(s, me, b);
    }
    BOOST_TEST(whole, "bound " << bound << on_rank());
    // The longest stream (from the last rank to the last rank) sets the rounds.
    const std::int64_t longest = std::int64_t(length(n - 1, n - 1));
    BOOST_TEST(rounds == (bound > 0 ? (longest + bound - 1) / bound : 1), "bound " << bound << on_rank());
  }
  BOOST_CHECK_THROW(exchange_bytes(std::vector<std::vector<std::byte>>(std::size_t(n + 1)), world()), ExchangeError);

  // Cell packets: rank r holds top cells t = r, r + n, ... of 12, each with a tree and particle
  // bytes of its own, sent to (t mod n) and ((t + 1) mod n).
  constexpr int kCells = 12;
  auto packet_of = [](int t) {
    CellPacket p;
    p.top = t;
    p.count = {std::uint64_t(t), std::uint64_t(2 * t + 1)};
    for (int b = 0; b < (t * 7) % 23; ++b) p.tree.push_back(std::byte(t + b));
    for (int b = 0; b < 50 + 31 * t; ++b) p.particles.push_back(std::byte(3 * t + b));
    return p;
  };
  std::vector<CellPacket> mine;
  std::vector<std::vector<std::int32_t>> recipients(kCells);
  std::vector<int> expected;
  for (int t = 0; t < kCells; ++t) {
    if (t % n == me) mine.push_back(packet_of(t));
    recipients[std::size_t(t)].push_back(t % n);
    if ((t + 1) % n != t % n) recipients[std::size_t(t)].push_back((t + 1) % n);
    for (auto r : recipients[std::size_t(t)])
      if (r == me) expected.push_back(t);
  }
  for (const std::int64_t bound : {0, 7, 1000}) {
    const auto held = route_packets(mine, recipients, world(), bound);
    BOOST_TEST_REQUIRE(held.size() == expected.size(), "bound " << bound << on_rank());
    for (std::size_t k = 0; k < held.size(); ++k) {
      const CellPacket want = packet_of(expected[k]);
      BOOST_TEST(held[k].top == want.top, "bound " << bound << on_rank());
      BOOST_TEST((held[k].count == want.count && held[k].tree == want.tree && held[k].particles == want.particles),
                 "top cell " << want.top << ", bound " << bound << on_rank());
    }
  }
  // A recipient that is not a rank: the same error on every rank (each checks its own packets,
  // so the packets of every rank name it).
  auto wrong = recipients;
  for (auto& r : wrong) r.push_back(n);
  BOOST_CHECK_THROW(route_packets(mine, wrong, world()), ExchangeError);
}

// (c3) Messages in pieces (domain/messages.h): sizes around the piece size, each rank to the
// next and from the one before, every byte in order.
BOOST_AUTO_TEST_CASE(messages_in_pieces_arrive_whole_at_every_size_about_a_piece) {
  const PieceSizeRestored restore;
  constexpr std::size_t kPiece = 16;
  set_message_piece_bytes(kPiece);
  const int n = ranks(), me = my_rank(), next = (me + 1) % n, before = (me + n - 1) % n;
  auto byte_of = [](int from, std::size_t size, std::size_t b) { return std::byte((from * 29 + size * 5 + b) & 0xff); };
  for (const std::size_t size : {std::size_t(0), kPiece - 1, kPiece, kPiece + 1, 3 * kPiece, 3 * kPiece + 7}) {
    std::vector<std::byte> out(size);
    for (std::size_t b = 0; b < size; ++b) out[b] = byte_of(me, size, b);
    std::vector<MPI_Request> requests;
    send_in_pieces(out.data(), out.size(), next, 99, world(), requests);
    // One request a whole piece, and one for the short (or empty) last piece.
    BOOST_TEST(requests.size() == size / kPiece + 1, "size " << size);
    const MessageBuffer in = receive_in_pieces(before, 99, world());
    MPI_Waitall(int(requests.size()), requests.data(), MPI_STATUSES_IGNORE);
    bool whole = in.size() == size;
    for (std::size_t b = 0; b < in.size() && whole; ++b) whole = in.data()[b] == byte_of(before, size, b);
    BOOST_TEST(whole, "size " << size << ": " << in.size() << " bytes arrived" << on_rank());
  }
}

// (c4) The top cells' data (domain/top_exchange.h) with a module of byte payloads: the
// summaries reach every rank, each whole cell the ranks whose cells need it, in messages of one
// piece and of many.
namespace {
struct BytesOfTopCells : TopCellData {
  std::size_t cells;
  std::span<const std::int32_t> owner;
  int rank;
  std::vector<int> summary_seen, whole_seen;
  std::vector<std::string> wrong;
  BytesOfTopCells(std::size_t n, std::span<const std::int32_t> o, int r) : cells(n), owner(o), rank(r) {}
  static std::vector<std::byte> payload(std::size_t top, bool whole) {
    std::vector<std::byte> out(whole ? 40 + 13 * top : 3 + top % 5);
    for (std::size_t b = 0; b < out.size(); ++b) out[b] = std::byte((top * 7 + b * (whole ? 3 : 1)) & 0xff);
    return out;
  }
  void begin_exchange() override { summary_seen.assign(cells, 0), whole_seen.assign(cells, 0); }
  bool pack_summary(std::size_t top, std::vector<std::byte>& out) const override {
    if (top % 4 == 3) return false;  // an empty cell: no summary
    const auto p = payload(top, false);
    out.insert(out.end(), p.begin(), p.end());
    return true;
  }
  void unpack_summary(std::size_t top, std::span<const std::byte> in) override {
    const auto p = payload(top, false);
    if (!std::equal(in.begin(), in.end(), p.begin(), p.end())) wrong.push_back("summary " + std::to_string(top));
    ++summary_seen[top];
  }
  bool needs(std::size_t source, std::size_t target) const override { return (source * 5 + target) % 3 == 0; }
  void pack_whole(std::size_t top, std::vector<std::byte>& out) const override {
    const auto p = payload(top, true);
    out.insert(out.end(), p.begin(), p.end());
  }
  void unpack_whole(std::size_t top, std::span<const std::byte> in) override {
    const auto p = payload(top, true);
    if (!std::equal(in.begin(), in.end(), p.begin(), p.end())) wrong.push_back("whole " + std::to_string(top));
    ++whole_seen[top];
  }
};
}  // namespace

BOOST_AUTO_TEST_CASE(top_cells_data_reaches_every_rank_that_needs_it_in_one_piece_or_many) {
  const PieceSizeRestored restore;
  constexpr std::size_t kCells = 30;
  const int n = ranks(), me = my_rank();
  std::vector<std::int32_t> owner(kCells);
  for (std::size_t t = 0; t < kCells; ++t) owner[t] = std::int32_t((t / 4) % std::size_t(n));
  for (const std::size_t piece : {std::size_t(1) << 30, std::size_t(50)}) {
    set_message_piece_bytes(piece);
    BytesOfTopCells data(kCells, owner, me);
    const TopExchangeReport report = exchange_top_cell_data(data, owner, world());
    BOOST_TEST(data.wrong.empty(), data.wrong.size() << " payloads differ, the first " << (data.wrong.empty() ? "" : data.wrong[0]) << on_rank());
    std::size_t summaries = 0, wholes = 0;
    for (std::size_t t = 0; t < kCells; ++t) {
      const bool foreign = owner[t] != me, has = t % 4 != 3;
      // Needed here: a non-empty local cell of this rank needs it (an empty one has no walks).
      bool needed = false;
      for (std::size_t u = 0; u < kCells; ++u) needed = needed || (owner[u] == me && u % 4 != 3 && data.needs(t, u));
      BOOST_TEST(data.summary_seen[t] == (foreign && has ? 1 : 0), "top cell " << t << on_rank());
      BOOST_TEST(data.whole_seen[t] == (foreign && has && needed ? 1 : 0), "top cell " << t << on_rank());
      summaries += foreign && has, wholes += foreign && has && needed;
    }
    BOOST_TEST(report.summaries == summaries);
    BOOST_TEST(report.cells_received == wholes);
    if (n > 1) BOOST_TEST(wholes > 0u, on_rank());
  }
}

// (d) Conserved sums over top cells: the same bits on any number of ranks.
BOOST_AUTO_TEST_CASE(sums_in_global_order_are_bitwise_those_of_one_rank) {
  for (const bool lattice : {true, false}) {
    const Particles full = lattice ? lattice_scene() : evrard_scene();
    const TopGrid grid = grid_of(full, lattice);
    const auto owner = scattered_owner(grid, ranks(), 4);
    const Particles local =
        distribute_initial_conditions(slab_of(full, my_rank(), ranks()), grid, owner, world());
    const std::vector<double> sums =
        sum_in_global_order(per_cell_sums(local, grid), kQuantities, owner, world());
    const std::vector<double> serial = serial_sums(full, grid);
    for (std::size_t q = 0; q < kQuantities; ++q)
      BOOST_TEST(std::bit_cast<std::uint64_t>(sums[q]) == std::bit_cast<std::uint64_t>(serial[q]),
                 "quantity " << q << ": " << sums[q] << " against " << serial[q] << on_rank());
    // The scalar form, on quantity 2 alone.
    std::vector<double> q2(grid.cells());
    const auto all = per_cell_sums(local, grid);
    for (std::size_t c = 0; c < grid.cells(); ++c) q2[c] = all[c * kQuantities + 2];
    BOOST_TEST(std::bit_cast<std::uint64_t>(sum_in_global_order(q2, owner, world())) ==
               std::bit_cast<std::uint64_t>(serial[2]));
    // The order matters for the third quantity: the particles' own order gives other bits.
    double naive = 0;
    for (const auto& s : full.species)
      for (std::size_t i = 0; i < s.size(); ++i)
        naive += s.data<double>(Field::masses)[i] * std::pow(10.0, 8 * std::sin(double(ids(s)[i])));
    say(std::string(lattice ? "lattice" : "evrard") + " sums: " + std::to_string(grid.cells()) +
        " cells; the third summed in generator order differs by " + sci((naive - serial[2]) / serial[2]));

    // The next step end: the smallest TimeEnd over all ranks.
    std::int64_t mine = std::numeric_limits<std::int64_t>::max(), expected = mine;
    for (const auto& s : local.species)
      for (std::size_t i = 0; i < s.size(); ++i)
        mine = std::min(mine, s.data<std::int64_t>(Field::ti_end)[i]);
    for (const auto& s : full.species)
      for (std::size_t i = 0; i < s.size(); ++i)
        expected = std::min(expected, s.data<std::int64_t>(Field::ti_end)[i]);
    BOOST_TEST(min_over_ranks(mine, world()) == expected);
  }
}

// (e) The ID check names a duplicated, a missing and an unexpected ID, on every rank.
BOOST_AUTO_TEST_CASE(id_check_names_the_offending_ids) {
  const Particles full = lattice_scene();
  const TopGrid grid = grid_of(full, true);
  const auto owner = scattered_owner(grid, ranks(), 5);
  Particles local = distribute_initial_conditions(slab_of(full, my_rank(), ranks()), grid, owner, world());
  const std::uint64_t n = id_count(full), last_gas = full.gas().size();
  // Who holds gas IDs 17 and last_gas, and where.
  const auto holder = [&](std::uint64_t id) { return owner[grid.cell_of(position(full.gas(), id - 1))]; };
  const int a = holder(17), b = holder(last_gas);
  const auto index_of = [&](std::uint64_t id) {
    const std::uint64_t* v = ids(local.gas());
    return std::size_t(std::lower_bound(v, v + local.gas().size(), id) - v);
  };
  const std::size_t ib = my_rank() == b ? index_of(last_gas) : 0;

  // last_gas renamed 17: a duplicate (and, against 1..n, last_gas missing).
  if (my_rank() == b) local.gas().data<std::uint64_t>(Field::particle_ids)[ib] = 17;
  const IdCheck dup = check_ids(local, world());
  BOOST_TEST(dup.duplicated == 1);
  BOOST_TEST(dup.message.find("ID 17 is held 2 times") != std::string::npos, dup.message);
  BOOST_TEST(dup.message.find("rank " + std::to_string(std::min(a, b)) + " (PartType0") != std::string::npos,
             dup.message);
  BOOST_TEST(
      dup.message.find("and rank " + std::to_string(std::max(a, b)) + " (PartType0") != std::string::npos,
      dup.message);
  const IdCheck both = check_ids(local, world(), IdRange{1, n});
  BOOST_TEST((both.duplicated == 1 && both.missing == 1 && both.unexpected == 0), both.message);
  BOOST_TEST(both.message.find("ID 17 is held 2 times") != std::string::npos, both.message);
  bool thrown = false;
  try {
    check_unique_ids(local, world());
  } catch (const ExchangeError& e) {
    thrown = std::string(e.what()) == dup.message;
  }
  BOOST_TEST(everywhere(thrown), "check_unique_ids throws the message on every rank");
  // The same message on every rank.
  std::uint64_t h = std::hash<std::string>{}(dup.message), lo = 0, hi = 0;
  MPI_Allreduce(&h, &lo, 1, MPI_UINT64_T, MPI_MIN, world());
  MPI_Allreduce(&h, &hi, 1, MPI_UINT64_T, MPI_MAX, world());
  BOOST_TEST(lo == hi);

  // last_gas renamed n + 7: last_gas missing (the smallest offender, named) and n + 7 unexpected.
  if (my_rank() == b) local.gas().data<std::uint64_t>(Field::particle_ids)[ib] = n + 7;
  const IdCheck gone = check_ids(local, world(), IdRange{1, n});
  BOOST_TEST((gone.duplicated == 0 && gone.missing == 1 && gone.unexpected == 1), gone.message);
  BOOST_TEST(gone.message.find("ID " + std::to_string(last_gas) + " is held by no rank") != std::string::npos,
             gone.message);
  BOOST_TEST(check_ids(local, world()).ok(), "no duplicate without an expected range");
  if (my_rank() == b) local.gas().data<std::uint64_t>(Field::particle_ids)[ib] = last_gas;
  BOOST_TEST(check_ids(local, world(), IdRange{1, n}).ok());
  say("ID check on " + std::to_string(n) + " particles: " + dup.message);
}

// A field set that differs between ranks, and a destination that is no rank, are internal
// errors thrown on every rank (no rank left waiting in a collective).
BOOST_AUTO_TEST_CASE(inconsistent_inputs_throw_on_every_rank) {
  const Particles full = evrard_scene();
  const TopGrid grid = grid_of(full, false);
  const auto owner = slab_owner(grid, ranks());
  {
    Particles local = slab_of(full, my_rank(), ranks());
    auto dest = owner_of_particles(local, grid, owner);
    if (my_rank() == ranks() - 1 && !dest.rank[0].empty()) dest.rank[0][0] = ranks();
    std::string what;
    try {
      exchange_particles(local, dest, world());
    } catch (const ExchangeError& e) {
      what = e.what();
    }
    BOOST_TEST(everywhere(what.find("has destination " + std::to_string(ranks())) != std::string::npos),
               what);
    BOOST_TEST(what.find("rank " + std::to_string(ranks() - 1)) != std::string::npos, what);
  }
  if (ranks() > 1) {
    scene::ModuleSet gravity_only;
    gravity_only.self_gravity = true;
    Particles local =
        my_rank() == 1 ? Particles::for_modules(gravity_only) : slab_of(full, my_rank(), ranks());
    std::string what;
    try {
      exchange_particles(local, owner_of_particles(local, grid, owner), world());
    } catch (const ExchangeError& e) {
      what = e.what();
    }
    BOOST_TEST(everywhere(what.find("different fields on rank 0 and rank 1") != std::string::npos), what);
    BOOST_TEST(what.find("SmoothingLength") != std::string::npos, what);
  }
}

// The slabs cut a set of n into pieces that tile [0, n), as even as they come.
BOOST_AUTO_TEST_CASE(slabs_tile_the_set) {
  for (std::uint64_t n : {0ull, 1ull, 2ull, 7ull, 1000ull, 1ull << 40})
    for (int p : {1, 2, 3, 7}) {
      std::uint64_t next = 0, lo = n, hi = 0;
      for (int r = 0; r < p; ++r) {
        const SlabRange s = slab_range(n, r, p);
        BOOST_TEST(s.first == next);
        next = s.first + s.count;
        lo = std::min(lo, s.count), hi = std::max(hi, s.count);
      }
      BOOST_TEST(next == n);
      BOOST_TEST(hi - std::min(lo, hi) <= 1u);
    }
}

int main(int argc, char* argv[]) { return banyan::testing::mpi_test::run_tests(argc, argv, "test_mpi_exchange"); }
