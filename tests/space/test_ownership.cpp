// Ownership of top cells in one process (the MPI runs are tests/mpi/test_space_ownership.cpp):
// a one-rank space owns everything and its rebuild is the grid-from-outside rebuild of its own
// inputs, bit for bit; the grid is a pure function of global quantities; and a space given
// another rank's owners, and only its own particles, splits exactly its top cells as the
// one-rank space does, leaves the others empty, and lists the foreign stencil cells.
#include <algorithm>
#include <bit>
#include <boost/test/unit_test.hpp>
#include <cmath>
#include <cstring>
#include <random>
#include <set>
#include <stdexcept>
#include <thread>

#include "base/error.h"
#include "space/space.h"
#include "space/ownership_checks.h"

using namespace banyan;
using namespace banyan::testing::ownership;
using particles::Field;
using space::Cell;
using space::CellIndex;

namespace {

/// Gas (with h) and collisionless particles, uniform or clustered, IDs 1..n over both species.
particles::Particles make_set(int dim, bool clustered, std::size_t n, unsigned seed) {
  scene::ModuleSet m;
  m.hydro = m.self_gravity = true;
  auto p = particles::Particles::for_modules(m);
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(0, 1);
  p.gas().resize(n);
  p.collisionless().resize(n / 4);
  std::uint64_t id = 1;
  for (int s = 0; s < particles::kSpeciesCount; ++s) {
    auto& st = p.species[s];
    for (std::size_t i = 0; i < st.size(); ++i) {
      for (int d = 0; d < 3; ++d) {
        double x = 0;
        if (d < dim) x = clustered ? 0.5 + 0.45 * std::pow(u(rng), 3) * (u(rng) < 0.5 ? -1 : 1) : u(rng);
        st.data<double>(Field::coordinates, d)[i] = x;
      }
      st.data<std::uint64_t>(Field::particle_ids)[i] = id++;
      if (s == 0)
        st.data<double>(Field::smoothing_length)[i] =
            std::pow(1.0 / double(n), 1.0 / dim) * (0.3 + 0.5 * u(rng));
    }
  }
  return p;
}

space::SpaceSettings settings_for(int dim, bool periodic) {
  space::SpaceSettings s;
  s.dimension = dim;
  s.periodic = periodic;
  s.cell_split_size = 12;
  s.kernel_support_factor = 2;
  s.max_top_cells = 8;
  return s;
}

double radius_of(const particles::Particles& p, double factor) {
  double h = 0;
  for (std::size_t i = 0; i < p.gas().size(); ++i)
    h = std::max(h, p.gas().data<double>(Field::smoothing_length)[i]);
  return factor * h;
}

/// Number of cells where the subtree of `ca` in `a` differs from that of `cb` in `b`: cells,
/// children in order, and the leaves' particles (IDs and coordinates) in order.
std::size_t subtree_differences(const space::Space& a, const particles::Particles& pa, CellIndex ca,
                                const space::Space& b, const particles::Particles& pb, CellIndex cb) {
  const Cell& x = a.cells()[ca];
  const Cell& y = b.cells()[cb];
  if (!same_cell(x, y)) return 1;
  std::size_t bad = 0;
  if (x.is_leaf()) {
    for (int s = 0; s < particles::kSpeciesCount; ++s)
      for (std::size_t k = 0; k < x.count[s]; ++k) {
        const std::size_t i = x.first[s] + k, j = y.first[s] + k;
        bool same = pa.species[s].data<std::uint64_t>(Field::particle_ids)[i] ==
                    pb.species[s].data<std::uint64_t>(Field::particle_ids)[j];
        for (int d = 0; d < 3; ++d)
          same = same && same_bits(pa.species[s].data<double>(Field::coordinates, d)[i],
                                   pb.species[s].data<double>(Field::coordinates, d)[j]);
        if (!same) return 1;
      }
    return 0;
  }
  for (int o = 0; o < space::kMaxChildren; ++o) {
    if ((x.children[o] == space::kNoCell) != (y.children[o] == space::kNoCell)) return 1;
    if (x.children[o] != space::kNoCell)
      bad += subtree_differences(a, pa, x.children[o], b, pb, y.children[o]);
  }
  return bad;
}

}  // namespace

BOOST_AUTO_TEST_CASE(one_rank_owns_every_top_cell) {
  for (int dim : {1, 2, 3})
    for (bool periodic : {true, false}) {
      auto p = make_set(dim, false, 2000, 3 + dim);
      space::Space sp(settings_for(dim, periodic));
      sp.rebuild(p, radius_of(p, 2));
      BOOST_TEST(sp.rank() == 0);
      BOOST_TEST(sp.owners().size() == sp.top_cells().size());
      BOOST_TEST(std::all_of(sp.owners().begin(), sp.owners().end(), [](std::int32_t o) { return o == 0; }));
      std::size_t foreign = 0;
      for (std::size_t c = 0; c < sp.cells().size(); ++c) foreign += !sp.is_local(CellIndex(c));
      BOOST_TEST(foreign == 0u);
      for (std::size_t t = 0; t < sp.top_cells().size(); ++t) {
        BOOST_TEST(sp.owner(t) == 0);
        BOOST_TEST(sp.top_cells()[t] == CellIndex(t));
      }
      BOOST_TEST(sp.foreign_neighbours().empty());
      // The geometry the space reports is that of its cells.
      const auto g = sp.top_geometry();
      BOOST_TEST(g.cells() == sp.top_cells().size());
      for (int d = 0; d < dim; ++d) {
        BOOST_TEST(same_bits(g.origin[d], sp.cells()[0].loc[d]));
        BOOST_TEST(same_bits(g.width[d], sp.cells()[0].width[d]));
      }
      // A checkpoint's tree comes back owned by rank 0 too.
      space::Space back(settings_for(dim, periodic));
      back.deserialize(sp.serialize());
      BOOST_TEST(back.owners() == sp.owners());
      BOOST_TEST(back.foreign_neighbours().empty());
      BOOST_TEST(back.serialize() == sp.serialize());
    }
}

BOOST_AUTO_TEST_CASE(rebuild_is_the_fixed_grid_rebuild_of_its_own_inputs) {
  for (int dim : {1, 2, 3})
    for (bool periodic : {true, false})
      for (bool clustered : {false, true}) {
        auto p = make_set(dim, clustered, 3000, 11 * dim + clustered);
        auto q = p;
        const double r = radius_of(p, 2);
        space::Space a(settings_for(dim, periodic)), b(settings_for(dim, periodic));
        a.rebuild(p, r, 5);
        b.rebuild(q, b.grid_inputs(q, r), space::Ownership{}, 5);
        BOOST_TEST(a.serialize() == b.serialize());
        for (int s = 0; s < particles::kSpeciesCount; ++s)
          for (Field f : p.species[s].fields()) {
            const auto x = p.species[s].bytes(f), y = q.species[s].bytes(f);
            BOOST_TEST(std::equal(x.begin(), x.end(), y.begin(), y.end()));
          }
        auto rad = [](const Cell& c) { return 2 * c.h_max; };
        const auto pa = a.leaf_pairs(rad), pb = b.leaf_pairs(rad);
        BOOST_TEST(pa.size() == pb.size());
        BOOST_TEST(std::memcmp(pa.data(), pb.data(), pa.size() * sizeof(space::CellPair)) == 0);
      }
}

BOOST_AUTO_TEST_CASE(a_rebuild_on_several_workers_is_the_serial_rebuild_bit_for_bit) {
  // The rebuild's passes (wrap, keys, ID sort, the top cells' trees, the permutation), the
  // leaves' measures, the bounds, the drift measure and the leaf pairs split into pieces on threads: the cells,
  // the particles' order and every measure are those of the serial space, bit for bit.
  ParallelFor threaded{3, [](std::size_t n, const ParallelFor::Body& body) {
                         std::atomic<std::size_t> next{0};
                         std::vector<std::thread> pool;
                         for (int w = 0; w < 3; ++w)
                           pool.emplace_back([&, w] {
                             for (std::size_t i; (i = next.fetch_add(1)) < n;) body(i, w);
                           });
                         for (auto& t : pool) t.join();
                       }};
  for (int dim : {1, 2, 3})
    for (bool periodic : {true, false})
      for (bool clustered : {false, true}) {
        auto p = make_set(dim, clustered, 5000, 7 * dim + clustered);
        // Some particles outside the box: the wrap has work to do.
        for (std::size_t i = 0; i < p.gas().size(); i += 97) p.gas().data<double>(Field::coordinates, 0)[i] += 1.5;
        auto q = p;
        const double r = radius_of(p, 2);
        space::Space a(settings_for(dim, periodic)), b(settings_for(dim, periodic));
        b.set_parallel(threaded);
        a.rebuild(p, r, 5);
        b.rebuild(q, r, 5);
        BOOST_TEST(a.serialize() == b.serialize());
        for (int s = 0; s < particles::kSpeciesCount; ++s)
          for (Field f : p.species[s].fields()) {
            const auto x = p.species[s].bytes(f), y = q.species[s].bytes(f);
            BOOST_TEST(std::equal(x.begin(), x.end(), y.begin(), y.end()));
          }
        // Half the leaves drifted to a later tick: bounds grown for the others, as serially.
        for (space::Space* sp : {&a, &b}) {
          auto& cells = sp->cells();
          for (std::size_t k = 0; k < sp->leaves().size(); k += 2) cells[sp->leaves()[k]].ti_drift = 9;
          sp->measure_positions(sp == &a ? p : q, std::span<const CellIndex>(sp->leaves()));
          sp->bounds_at(9, 0.01, 1.2);
        }
        BOOST_TEST(a.serialize() == b.serialize());
        const auto ma = a.drift_measure(), mb = b.drift_measure();
        BOOST_TEST(same_bits(ma.h_max, mb.h_max));
        BOOST_TEST(same_bits(ma.top_drift, mb.top_drift));
        BOOST_TEST(ma.leaf_strayed == mb.leaf_strayed);
        // The leaf pairs, all and those of active cells, in the same order.
        std::vector<std::uint8_t> active(a.cells().size(), 0);
        for (std::size_t c = 0; c < active.size(); c += 3) active[c] = 1;
        auto rad = [](const Cell& c) { return 2 * c.h_max; };
        for (bool symmetric : {true, false})
          for (std::span<const std::uint8_t> act : {std::span<const std::uint8_t>(), std::span<const std::uint8_t>(active)}) {
            const auto pa = a.leaf_pairs(rad, symmetric, act), pb = b.leaf_pairs(rad, symmetric, act);
            BOOST_TEST(pa.size() == pb.size());
            BOOST_TEST(std::memcmp(pa.data(), pb.data(), pa.size() * sizeof(space::CellPair)) == 0);
          }
      }
}

BOOST_AUTO_TEST_CASE(row_pieces_cut_long_ranges_and_group_short_ones) {
  // Every row once, in order; no piece longer than asked; about that many rows a task.
  const std::vector<std::pair<std::size_t, std::size_t>> ranges = {{0, 40000}, {40000, 40010}, {50000, 50020}, {60000, 60000}};
  const auto w = particles::row_pieces(ranges, 16384);
  const std::vector<std::pair<std::size_t, std::size_t>> expected = {
      {0, 16384}, {16384, 32768}, {32768, 40000}, {40000, 40010}, {50000, 50020}};
  BOOST_TEST(w.pieces == expected);
  BOOST_TEST(w.grain == 2u);  // 16384 rows a task over 5 pieces of 40030 rows
  BOOST_TEST(particles::row_pieces({}, 16384).pieces.empty());
  BOOST_TEST(particles::row_pieces({{0, 100}, {200, 300}}, 16384).grain == 163u);
}

BOOST_AUTO_TEST_CASE(the_grid_is_a_function_of_global_quantities) {
  // Inputs combined over parts as MPI would (min, max, sum, max) give the whole set's bits,
  // whatever the cut; and top_grid of equal inputs is equal.
  for (int dim : {1, 2, 3})
    for (bool periodic : {true, false}) {
      auto p = make_set(dim, true, 4000, 40 + dim);
      space::Space sp(settings_for(dim, periodic));
      const space::GridInputs whole = sp.grid_inputs(p, radius_of(p, 2));
      for (int parts : {2, 3, 7}) {
        space::GridInputs sum;
        for (int r = 0; r < parts; ++r) {
          auto part = particles::Particles::for_modules([] {
            scene::ModuleSet m;
            m.hydro = m.self_gravity = true;
            return m;
          }());
          for (int s = 0; s < particles::kSpeciesCount; ++s)
            for (std::size_t i = 0; i < p.species[s].size(); ++i)
              if (int((i * 2654435761u) % parts) == r) part.species[s].append_from(p.species[s], i);
          const auto in = sp.grid_inputs(part, radius_of(part, 2));
          // The same part read in place as rows of the whole set (a rank's own particles among
          // its proxies): the same inputs.
          particles::RowRanges rows;
          for (int s = 0; s < particles::kSpeciesCount; ++s)
            for (std::size_t i = 0; i < p.species[s].size(); ++i)
              if (int((i * 2654435761u) % parts) == r) {
                if (!rows[s].empty() && rows[s].back().second == i) ++rows[s].back().second;
                else rows[s].push_back({i, i + 1});
              }
          const auto in_rows = sp.grid_inputs(p, radius_of(part, 2), &rows);
          BOOST_TEST(same_bits(in_rows.lo, in.lo));
          BOOST_TEST(same_bits(in_rows.hi, in.hi));
          BOOST_TEST(in_rows.particles == in.particles);
          for (int d = 0; d < 3; ++d) {
            sum.lo[d] = std::min(sum.lo[d], in.lo[d]);
            sum.hi[d] = std::max(sum.hi[d], in.hi[d]);
          }
          sum.particles += in.particles;
          sum.interaction_radius = std::max(sum.interaction_radius, in.interaction_radius);
        }
        BOOST_TEST(same_bits(sum.lo, whole.lo));
        BOOST_TEST(same_bits(sum.hi, whole.hi));
        BOOST_TEST(sum.particles == whole.particles);
        BOOST_TEST(same_bits(sum.interaction_radius, whole.interaction_radius));
        const auto g1 = space::Space::top_grid(sp.settings(), sum),
                   g2 = space::Space::top_grid(sp.settings(), whole);
        BOOST_TEST(g1.dims == g2.dims);
        BOOST_TEST(same_bits(g1.origin, g2.origin));
        BOOST_TEST(same_bits(g1.width, g2.width));
      }
      // And the space builds that grid.
      sp.rebuild(p, whole.interaction_radius);
      const auto g = space::Space::top_grid(sp.settings(), whole), h = sp.top_geometry();
      BOOST_TEST(g.dims == h.dims);
      BOOST_TEST(same_bits(g.origin, h.origin));
      BOOST_TEST(same_bits(g.width, h.width));
    }
  // The periodic rule refuses a radius over a third of the box.
  space::GridInputs big;
  big.particles = 100;
  big.interaction_radius = 0.34;
  BOOST_CHECK_THROW(space::Space::top_grid(settings_for(3, true), big), NumericalError);
}

BOOST_AUTO_TEST_CASE(a_rank_splits_its_own_top_cells_as_one_rank_does) {
  // One process plays each rank of a few owner rules: it keeps the particles of its top cells
  // (in the one-rank space's order) and rebuilds with the global inputs and the owners.
  int cases = 0;
  std::size_t neighbours_total = 0, pairs_total = 0;
  for (int dim : {1, 2, 3})
    for (bool periodic : {true, false}) {
      auto full = make_set(dim, true, 4000, 70 + dim);
      const auto settings = settings_for(dim, periodic);
      space::Space ref(settings);
      const space::GridInputs global = ref.grid_inputs(full, radius_of(full, 2));
      ref.rebuild(full, global, space::Ownership{}, 3);
      const auto g = ref.top_geometry();
      const std::size_t ntop = g.cells();
      for (int nparts : {2, 3}) {
        // Slabs of x columns, and a scatter.
        for (int rule = 0; rule < 2; ++rule) {
          std::vector<std::int32_t> owner(ntop);
          for (std::size_t c = 0; c < ntop; ++c)
            owner[c] = rule == 0 ? std::int32_t(std::int64_t(c % g.dims[0]) * nparts / g.dims[0])
                                 : std::int32_t((c * 7 + c / 3) % nparts);
          std::size_t total_local = 0;
          for (int rank = 0; rank < nparts; ++rank) {
            auto mine = particles::Particles::for_modules([] {
              scene::ModuleSet m;
              m.hydro = m.self_gravity = true;
              return m;
            }());
            for (std::size_t t = 0; t < ntop; ++t) {
              if (owner[t] != rank) continue;
              const Cell& c = ref.cells()[t];
              for (int s = 0; s < particles::kSpeciesCount; ++s)
                for (std::size_t i = c.first[s]; i < c.first[s] + c.count[s]; ++i)
                  mine.species[s].append_from(full.species[s], i);
            }
            space::Space sp(settings);
            sp.rebuild(mine, global, space::Ownership{rank, owner}, 3);
            BOOST_TEST(sp.top_geometry().dims == g.dims);
            BOOST_TEST(same_bits(sp.top_geometry().origin, g.origin));
            BOOST_TEST(same_bits(sp.top_geometry().width, g.width));
            BOOST_TEST(sp.rank() == rank);
            BOOST_TEST(sp.owners() == owner);
            const auto top = top_of(sp);
            std::size_t wrong_flag = 0, differences = 0, local_leaf_particles = 0;
            for (std::size_t c = 0; c < sp.cells().size(); ++c)
              wrong_flag += sp.is_local(CellIndex(c)) != (owner[top[c]] == rank);
            for (std::size_t t = 0; t < ntop; ++t) {
              const Cell& c = sp.cells()[t];
              if (owner[t] == rank) {
                differences += subtree_differences(sp, mine, CellIndex(t), ref, full, CellIndex(t));
              } else {
                BOOST_TEST((c.size() == 0 && c.is_leaf() && c.foreign));
              }
            }
            for (CellIndex l : sp.leaves())
              if (sp.is_local(l)) local_leaf_particles += sp.cells()[l].size();
            BOOST_TEST(wrong_flag == 0u);
            BOOST_TEST(differences == 0u);
            BOOST_TEST(local_leaf_particles == mine.total());
            total_local += local_leaf_particles;
            // The proxies: the foreign top cells touching a local one.
            const auto expected = touching_foreign(sp);
            BOOST_TEST(sp.foreign_neighbours() == expected);
            BOOST_TEST(std::is_sorted(sp.foreign_neighbours().begin(), sp.foreign_neighbours().end()));
            // Leaf pairs: those of the one-rank space between two of this rank's cells, in the
            // same order (cells named by their corner and depth).
            const auto [mine_pairs, ref_pairs] = local_and_reference_pairs(sp, ref, owner, rank);
            BOOST_TEST((mine_pairs == ref_pairs));
            neighbours_total += expected.size();
            pairs_total += mine_pairs.size();
            ++cases;
          }
          BOOST_TEST(total_local == full.total());
        }
      }
    }
  BOOST_TEST_MESSAGE(cases << " (dimension, boundary, ranks, owner rule, rank) cases: " << neighbours_total
                           << " foreign neighbours, " << pairs_total << " local leaf pairs");
  BOOST_TEST(neighbours_total > 0u);
  BOOST_TEST(pairs_total > 0u);
}

BOOST_AUTO_TEST_CASE(a_particle_in_a_foreign_cell_or_a_wrong_owner_count_is_refused) {
  auto p = make_set(3, false, 2000, 99);
  space::Space sp(settings_for(3, true));
  const auto in = sp.grid_inputs(p, radius_of(p, 2));
  const std::size_t ntop = space::Space::top_grid(sp.settings(), in).cells();
  std::vector<std::int32_t> owner(ntop, 0);
  owner[ntop / 2] = 1;
  BOOST_CHECK_THROW(sp.rebuild(p, in, space::Ownership{0, owner}), std::logic_error);
  BOOST_CHECK_THROW(sp.rebuild(p, in, space::Ownership{0, std::vector<std::int32_t>(ntop + 1, 0)}),
                    std::invalid_argument);
}
