// The space over MPI ranks (src/space/space.h: GridInputs, Ownership) under mpirun on 1, 2 and 3
// ranks: each rank keeps its slab of a deterministic set, the ranks reduce the grid's inputs
// (global bounds, count, largest search radius), distribute the particles to the owners of their
// top cells (domain/exchange.h) and rebuild on the fixed grid with the owners. Then on every
// rank: the grid is bitwise the same as on the others and as the one-rank space of the whole
// set; the local leaves hold every particle exactly once over the ranks; each local top cell's
// tree is the one-rank tree of that cell (cells, bounds, particle order); the local leaf pairs
// are the one-rank pairs between local cells, in the same order; and foreign_neighbours() is
// the brute-force set of foreign top cells touching a local one, which holds every foreign
// particle within the search radius of a local one. The one-rank references are built on every
// rank from the whole set, so nothing needs gathering.
#define BOOST_TEST_MODULE mpi_space_ownership
#define BOOST_TEST_NO_MAIN
#include <mpi.h>

#include <algorithm>
#include <bit>
#include <boost/test/unit_test.hpp>
#include <cmath>
#include <cstring>
#include <iostream>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "domain/exchange.h"
#include "ics/generators.h"
#include "scene/parameters.h"
#include "space/space.h"
#include "support/mpi_test.h"
#include "space/ownership_checks.h"

using namespace banyan;
using namespace banyan::testing::ownership;
using namespace banyan::testing::mpi_test;
using namespace banyan::domain;
using particles::Field;
using particles::Particles;
using space::Cell;
using space::CellIndex;

namespace {


/// A periodic scene whose trees are deep somewhere: 16^3 gas on a lattice and 2000 collisionless
/// particles in a cluster (no smoothing length limits their cells' splitting).
Particles lattice_and_cluster() {
  Particles p = generate("uniform", {"InitialConditions:n:16", "InitialConditions:lattice:cubic"});
  auto& s = p.collisionless();
  const std::size_t n = 2000, first = p.gas().size() + 1;
  s.resize(n);
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> u(0, 1);
  const double centre[3] = {0.3, 0.62, 0.5};
  for (std::size_t i = 0; i < n; ++i) {
    for (int d = 0; d < 3; ++d)
      s.data<double>(Field::coordinates, d)[i] =
          centre[d] + 0.25 * std::pow(u(rng), 3) * (u(rng) < 0.5 ? -1 : 1);
    s.data<double>(Field::masses)[i] = 1.0 / double(n);
    s.data<std::uint64_t>(Field::particle_ids)[i] = first + i;
  }
  return p;
}

/// The Evrard sphere, 3000 gas particles (open box).
Particles evrard() { return generate("evrard", {"InitialConditions:n:3000"}); }

double largest_radius(const Particles& p, double factor) {
  const auto& g = p.gas();
  double h = 0;
  for (std::size_t i = 0; i < g.size(); ++i) h = std::max(h, g.data<double>(Field::smoothing_length)[i]);
  return factor * h;
}

/// Cells of the subtree of `ca` in `a` that differ from `cb`'s in `b` (leaves: particle IDs
/// and coordinates in order too), and the cells compared.
void compare_subtrees(const space::Space& a, const Particles& pa, CellIndex ca, const space::Space& b,
                      const Particles& pb, CellIndex cb, std::size_t& compared, std::size_t& differing) {
  ++compared;
  const Cell& x = a.cells()[ca];
  const Cell& y = b.cells()[cb];
  if (!same_cell(x, y)) {
    ++differing;
    return;
  }
  if (x.is_leaf()) {
    for (int s = 0; s < particles::kSpeciesCount; ++s)
      for (std::size_t k = 0; k < x.count[s]; ++k) {
        const std::size_t i = x.first[s] + k, j = y.first[s] + k;
        if (pa.species[s].data<std::uint64_t>(Field::particle_ids)[i] !=
                pb.species[s].data<std::uint64_t>(Field::particle_ids)[j] ||
            !same_bits(position(pa.species[s], i), position(pb.species[s], j))) {
          ++differing;
          return;
        }
      }
    return;
  }
  for (int o = 0; o < space::kMaxChildren; ++o) {
    if ((x.children[o] == space::kNoCell) != (y.children[o] == space::kNoCell)) {
      ++differing;
      return;
    }
    if (x.children[o] != space::kNoCell)
      compare_subtrees(a, pa, x.children[o], b, pb, y.children[o], compared, differing);
  }
}

/// True on every rank when the `n` words are the same on every rank.
bool same_on_every_rank(std::vector<std::uint64_t> words) {
  std::vector<std::uint64_t> lo(words.size()), hi(words.size());
  MPI_Allreduce(words.data(), lo.data(), int(words.size()), MPI_UINT64_T, MPI_MIN, world());
  MPI_Allreduce(words.data(), hi.data(), int(words.size()), MPI_UINT64_T, MPI_MAX, world());
  return lo == hi;
}

std::vector<std::uint64_t> geometry_words(const space::TopGeometry& g) {
  std::vector<std::uint64_t> w;
  for (int d = 0; d < 3; ++d) {
    w.push_back(std::uint64_t(g.dims[d]));
    w.push_back(std::bit_cast<std::uint64_t>(g.origin[d]));
    w.push_back(std::bit_cast<std::uint64_t>(g.width[d]));
  }
  return w;
}

struct Scene {
  std::string name;
  Particles full;
  bool periodic;
};

enum class Rule { slabs, scattered, all_on_rank0 };
const char* name_of(Rule r) {
  return r == Rule::slabs ? "slabs of x columns" : r == Rule::scattered ? "scattered cells" : "all on rank 0";
}

/// Owners (domain::partition has not landed): slabs of x columns, a scatter of cells, or
/// everything on rank 0 (the other ranks own no cell).
std::vector<std::int32_t> owners(const space::TopGeometry& g, Rule rule, int nparts) {
  std::vector<std::int32_t> owner(g.cells(), 0);
  for (std::size_t c = 0; c < owner.size(); ++c) {
    if (rule == Rule::slabs) owner[c] = std::int32_t(std::int64_t(c % g.dims[0]) * nparts / g.dims[0]);
    if (rule == Rule::scattered) owner[c] = std::int32_t((c * 7 + c / 5) % std::size_t(nparts));
  }
  return owner;
}

void check_scene(const Scene& scene, Rule rule) {
  const int rank = my_rank(), size = ranks();
  const std::string what = scene.name + ", " + name_of(rule) + " (rank " + std::to_string(rank) + " of " +
                           std::to_string(size) + ")";
  space::SpaceSettings settings;
  settings.dimension = 3;
  settings.periodic = scene.periodic;
  settings.cell_split_size = 16;
  settings.kernel_support_factor = 0.5;
  settings.max_top_cells = 8;

  // The grid's inputs, reduced over the ranks from each rank's slab.
  Particles held = slab_of(scene.full, rank, size);
  space::GridInputs global;
  {
    const Bounds b = global_bounds(held, settings.dimension, world());
    global.lo = b.lo;
    global.hi = b.hi;
    global.particles = std::uint64_t(global_count(held, world()).total);
    const double mine = largest_radius(held, settings.kernel_support_factor);
    MPI_Allreduce(&mine, &global.interaction_radius, 1, MPI_DOUBLE, MPI_MAX, world());
  }
  const space::TopGeometry g = space::Space::top_grid(settings, global);
  const TopGrid grid = top_grid_of(settings, g);
  const std::vector<std::int32_t> owner = owners(g, rule, size);
  Particles local = distribute_initial_conditions(std::move(held), grid, owner, world());
  space::Space sp(settings);
  sp.rebuild(local, global, space::Ownership{rank, owner}, 0);

  // The one-rank space of the whole set (its particles are in ID order, as the exchange sorts).
  Particles full = scene.full;
  for (const auto& s : full.species) {
    const auto* id = s.data<std::uint64_t>(Field::particle_ids);
    BOOST_REQUIRE(std::is_sorted(id, id + s.size()));
  }
  space::Space ref(settings);
  ref.rebuild(full, largest_radius(full, settings.kernel_support_factor), 0);

  // (1) The same grid on every rank, bitwise that of one rank.
  BOOST_TEST(same_on_every_rank(geometry_words(sp.top_geometry())), what);
  BOOST_TEST((geometry_words(sp.top_geometry()) == geometry_words(ref.top_geometry())), what);
  BOOST_TEST(sp.owners() == owner, what);
  const std::size_t ntop = g.cells();

  // (2) The local leaves hold every particle once over the ranks.
  std::array<std::vector<int>, particles::kSpeciesCount> covered;
  for (int s = 0; s < particles::kSpeciesCount; ++s) covered[s].assign(local.species[s].size(), 0);
  std::int64_t in_local_leaves = 0, in_foreign = 0;
  for (CellIndex l : sp.leaves()) {
    const Cell& c = sp.cells()[l];
    if (!sp.is_local(l)) {
      in_foreign += std::int64_t(c.size());
      continue;
    }
    for (int s = 0; s < particles::kSpeciesCount; ++s)
      for (std::size_t i = c.first[s]; i < c.first[s] + c.count[s]; ++i) ++covered[s][i];
    in_local_leaves += std::int64_t(c.size());
  }
  std::size_t not_once = 0;
  for (const auto& v : covered)
    not_once += std::size_t(std::count_if(v.begin(), v.end(), [](int k) { return k != 1; }));
  BOOST_TEST(not_once == 0u, what);
  BOOST_TEST(in_foreign == 0, what);
  BOOST_TEST(sum_over_ranks(in_local_leaves) == std::int64_t(full.total()), what);
  const IdCheck ids = check_ids(local, world(), IdRange{1, full.total()});
  BOOST_TEST(ids.ok(), what << ": " << ids.message);

  // (3) Every cell's flag, and each local top cell's tree that of one rank.
  const auto top = top_of(sp);
  std::size_t wrong_flag = 0, compared = 0, differing = 0, foreign_not_empty = 0;
  for (std::size_t c = 0; c < sp.cells().size(); ++c)
    wrong_flag += sp.is_local(CellIndex(c)) != (owner[top[c]] == rank);
  for (std::size_t t = 0; t < ntop; ++t) {
    if (owner[t] == rank)
      compare_subtrees(sp, local, CellIndex(t), ref, full, CellIndex(t), compared, differing);
    else
      foreign_not_empty += !(sp.cells()[t].size() == 0 && sp.cells()[t].is_leaf());
  }
  BOOST_TEST(wrong_flag == 0u, what);
  BOOST_TEST(differing == 0u, what << ": " << differing << " of " << compared << " cells differ");
  BOOST_TEST(foreign_not_empty == 0u, what);
  BOOST_TEST(sum_over_ranks(std::int64_t(compared)) == std::int64_t(ref.cells().size()), what);

  // (4) The local leaf pairs: the one-rank pairs between two local cells, in the same order.
  const auto [mine_pairs, ref_pairs] = local_and_reference_pairs(sp, ref, owner, rank);
  BOOST_TEST((mine_pairs == ref_pairs),
             what << ": " << mine_pairs.size() << " leaf pairs, one rank's " << ref_pairs.size());

  // (5) The proxies: foreign top cells touching a local one, in index order; and among them the
  // cell of every foreign particle within the search radius of a local one, and (what keeps
  // them enough while particles drift until the next rebuild) within a top cell's width.
  const auto expected = touching_foreign(sp);
  BOOST_TEST(sp.foreign_neighbours() == expected, what);
  const double R = global.interaction_radius;
  double width = g.width[0];
  for (int d = 1; d < settings.dimension; ++d) width = std::min(width, g.width[d]);
  const double reach = 0.999 * width;
  BOOST_REQUIRE(R <= reach);
  std::vector<std::uint8_t> within(ntop, 0);  // 1: within reach, 2: within the search radius too
  for (const auto& ls : local.species)
    for (std::size_t i = 0; i < ls.size(); ++i) {
      const auto a = position(ls, i);
      for (const auto& fs : full.species)
        for (std::size_t j = 0; j < fs.size(); ++j) {
          const auto b = position(fs, j);
          double r2 = 0;
          for (int d = 0; d < 3; ++d) {
            double dx = b[d] - a[d];
            if (settings.periodic) dx -= settings.box[d] * std::round(dx / settings.box[d]);
            r2 += dx * dx;
          }
          if (r2 >= reach * reach) continue;
          const std::size_t t = grid.cell_of(b);
          if (owner[t] != rank) within[t] = std::max<std::uint8_t>(within[t], r2 < R * R ? 2 : 1);
        }
    }
  std::size_t missing = 0, needed = 0, near = 0;
  for (std::size_t t = 0; t < ntop; ++t) {
    if (!within[t]) continue;
    ++near;
    needed += within[t] == 2;
    missing +=
        !std::binary_search(sp.foreign_neighbours().begin(), sp.foreign_neighbours().end(), CellIndex(t));
  }
  BOOST_TEST(missing == 0u,
             what << ": " << missing << " of " << near << " cells with particles in reach missing");
  if (size == 1) BOOST_TEST(sp.foreign_neighbours().empty(), what);
  if (rule == Rule::all_on_rank0 && rank > 0) {
    BOOST_TEST(local.total() == 0u, what);
    BOOST_TEST(sp.foreign_neighbours().empty(), what);
  }

  std::ostringstream os;
  os << scene.name << ", " << name_of(rule) << ": grid " << g.dims[0] << "x" << g.dims[1] << "x" << g.dims[2]
     << ", " << sum_over_ranks(std::int64_t(compared))
     << " local cells over the ranks (one rank: " << ref.cells().size()
     << "), foreign neighbours on rank 0: " << sp.foreign_neighbours().size()
     << " (with particles within the search radius " << R << " of a local one: " << needed
     << ", within a top cell's width: " << near << ")";
  say(os.str());
}

}  // namespace

BOOST_AUTO_TEST_CASE(every_rank_builds_the_one_rank_trees_of_its_top_cells) {
  const Scene scenes[] = {{"periodic lattice and cluster", lattice_and_cluster(), true},
                          {"Evrard sphere", evrard(), false}};
  for (const auto& scene : scenes)
    for (Rule rule : {Rule::slabs, Rule::scattered, Rule::all_on_rank0}) check_scene(scene, rule);
}

BOOST_AUTO_TEST_CASE(a_particle_left_in_a_foreign_cell_is_refused) {
  // The slabs of the generator's order, not exchanged: most particles lie in other ranks'
  // cells (on more than one rank), and the rebuild says so instead of building a wrong tree.
  space::SpaceSettings settings;
  settings.periodic = true;
  settings.kernel_support_factor = 0.5;
  Particles held = slab_of(lattice_and_cluster(), my_rank(), ranks());
  space::Space sp(settings);
  space::GridInputs in = sp.grid_inputs(held, 0);
  in.particles = std::uint64_t(global_count(held, world()).total);
  const auto owner = owners(space::Space::top_grid(settings, in), Rule::scattered, ranks());
  if (ranks() == 1)
    BOOST_CHECK_NO_THROW(sp.rebuild(held, in, space::Ownership{my_rank(), owner}));
  else
    BOOST_CHECK_THROW(sp.rebuild(held, in, space::Ownership{my_rank(), owner}), std::logic_error);
}

int main(int argc, char* argv[]) { return banyan::testing::mpi_test::run_tests(argc, argv, "test_mpi_space_ownership"); }
