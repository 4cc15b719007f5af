#define BOOST_TEST_MODULE space
#include <boost/test/unit_test.hpp>

#include <cmath>
#include <random>
#include <set>

#include "space/space.h"

using namespace banyan;
using particles::Field;

namespace {

enum class Layout { random, clustered, lattice };

struct Setup {
  int dim;
  bool periodic;
  Layout layout;
  std::size_t n;
  /// > 0: particle 0's smoothing length (one particle reaching most of the box).
  double giant_h = 0;
};

particles::Particles make_particles(const Setup& s, std::mt19937_64& rng) {
  scene::ModuleSet m;
  m.hydro = true;
  auto p = particles::Particles::for_modules(m);
  auto& gas = p.gas();
  std::uniform_real_distribution<double> u(0, 1);
  std::size_t n = s.n;
  std::size_t side = 0;
  if (s.layout == Layout::lattice) {
    side = static_cast<std::size_t>(std::round(std::pow(double(n), 1.0 / s.dim)));
    n = static_cast<std::size_t>(std::pow(double(side), s.dim));
  }
  gas.resize(n);
  double* h = gas.data<double>(Field::smoothing_length);
  for (std::size_t i = 0; i < n; ++i) {
    double x[3] = {0, 0, 0};
    if (s.layout == Layout::lattice) {
      std::size_t k = i;
      for (int d = 0; d < s.dim; ++d) {
        x[d] = (double(k % side) + 0.5) / double(side);
        k /= side;
      }
    } else if (s.layout == Layout::clustered) {
      // Plummer-like cluster: radius from the inverse cumulative mass, truncated.
      const double m = 0.999 * u(rng);
      const double r = 0.05 / std::sqrt(std::pow(m, -2.0 / 3.0) - 1.0);
      double dir[3], norm = 0;
      for (int d = 0; d < s.dim; ++d) {
        dir[d] = u(rng) - 0.5;
        norm += dir[d] * dir[d];
      }
      norm = std::sqrt(norm) + 1e-300;
      for (int d = 0; d < s.dim; ++d) x[d] = 0.5 + std::min(r, 0.45) * dir[d] / norm;
    } else {
      for (int d = 0; d < s.dim; ++d) x[d] = u(rng);
    }
    for (int d = 0; d < 3; ++d) gas.data<double>(Field::coordinates, d)[i] = x[d];
    gas.data<std::uint64_t>(Field::particle_ids)[i] = i;
    // Smoothing lengths spread over a factor 10, larger in sparse regions for the cluster.
    const double spacing = std::pow(1.0 / double(n), 1.0 / s.dim);
    h[i] = spacing * (0.4 + 0.8 * u(rng));
    if (s.layout == Layout::clustered) {
      double r2 = 0;
      for (int d = 0; d < s.dim; ++d) r2 += (x[d] - 0.5) * (x[d] - 0.5);
      h[i] *= 0.3 + 3 * std::sqrt(r2);
    }
  }
  if (s.giant_h > 0 && n) h[0] = s.giant_h;
  return p;
}

double periodic_distance(const double* a, const double* b, int dim, bool periodic) {
  double r2 = 0;
  for (int d = 0; d < dim; ++d) {
    double dx = a[d] - b[d];
    if (periodic) dx -= std::round(dx);
    r2 += dx * dx;
  }
  return std::sqrt(r2);
}

/// How many check_completeness calls selected fewer pairs of the smaller radius (else the
/// selection would be tested on nothing).
int selections_that_removed = 0;

/// Checks every neighbour pair is found once; returns the number of leaves.
std::size_t check_completeness(const Setup& s, unsigned seed) {
  std::mt19937_64 rng(seed);
  auto p = make_particles(s, rng);
  const double factor = 2.0;  // search radius = 2 h
  space::SpaceSettings set;
  set.dimension = s.dim;
  set.periodic = s.periodic;
  set.box = {1, 1, 1};
  set.cell_split_size = 16;
  set.kernel_support_factor = factor;
  space::Space sp(set);
  const double* h0 = p.gas().data<double>(Field::smoothing_length);
  double rmax = 0;
  for (std::size_t i = 0; i < p.gas().size(); ++i) rmax = std::max(rmax, factor * h0[i]);
  sp.rebuild(p, rmax);

  const auto& gas = p.gas();
  const std::size_t n = gas.size();
  const double* h = gas.data<double>(Field::smoothing_length);
  const auto* id = gas.data<std::uint64_t>(Field::particle_ids);
  auto pos = [&](std::size_t i, double* x) {
    for (int d = 0; d < 3; ++d) x[d] = gas.data<double>(Field::coordinates, d)[i];
  };
  // Brute force: unordered pairs closer than max(r_i, r_j).
  std::set<std::pair<std::uint64_t, std::uint64_t>> expected;
  for (std::size_t i = 0; i < n; ++i)
    for (std::size_t j = i + 1; j < n; ++j) {
      double a[3], b[3];
      pos(i, a);
      pos(j, b);
      if (periodic_distance(a, b, s.dim, s.periodic) < factor * std::max(h[i], h[j]))
        expected.insert({std::min(id[i], id[j]), std::max(id[i], id[j])});
    }
  // From the cells: self pairs inside every leaf, and every leaf pair with its shift.
  std::set<std::pair<std::uint64_t, std::uint64_t>> found;
  std::size_t duplicates = 0;
  auto consider = [&](std::size_t i, std::size_t j, const std::array<double, 3>& shift) {
    double a[3], b[3];
    pos(i, a);
    pos(j, b);
    double r2 = 0;
    for (int d = 0; d < s.dim; ++d) r2 += std::pow(b[d] + shift[d] - a[d], 2);
    if (std::sqrt(r2) < factor * std::max(h[i], h[j]))
      if (!found.insert({std::min(id[i], id[j]), std::max(id[i], id[j])}).second) ++duplicates;
  };
  for (auto l : sp.leaves()) {
    const auto& c = sp.cells()[l];
    for (std::size_t i = c.first[0]; i < c.first[0] + c.count[0]; ++i)
      for (std::size_t j = i + 1; j < c.first[0] + c.count[0]; ++j) consider(i, j, {0, 0, 0});
  }
  auto pairs = sp.leaf_pairs([&](const space::Cell& c) { return factor * c.h_max; });
  for (const auto& cp : pairs) {
    const auto& a = sp.cells()[cp.ci];
    const auto& b = sp.cells()[cp.cj];
    for (std::size_t i = a.first[0]; i < a.first[0] + a.count[0]; ++i)
      for (std::size_t j = b.first[0]; j < b.first[0] + b.count[0]; ++j) consider(i, j, cp.shift);
  }
  BOOST_TEST_MESSAGE("dim " << s.dim << (s.periodic ? " periodic" : " open") << " layout " << int(s.layout) << ": "
                            << n << " particles, " << sp.leaves().size() << " leaves, " << pairs.size()
                            << " leaf pairs, " << expected.size() << " neighbour pairs");
  BOOST_TEST(duplicates == 0u);
  BOOST_TEST(found.size() == expected.size());
  BOOST_TEST((found == expected));
  BOOST_TEST(sp.leaves().size() > 1u);

  // The pairs of a smaller radius, selected from these (Space::pairs_among: the engine's drift
  // pairs, selected for each graph of the step), are leaf_pairs' list for it in the same order,
  // with every cell and, from the pairs of the same active leaves, with a random set of them
  // (their parents marked as Engine::find_active marks them).
  const auto narrow = [&](const space::Cell& c) { return 0.5 * factor * c.h_max; };
  auto same = [](const std::vector<space::CellPair>& a, const std::vector<space::CellPair>& b) {
    if (a.size() != b.size()) return false;
    for (std::size_t k = 0; k < a.size(); ++k)
      if (a[k].ci != b[k].ci || a[k].cj != b[k].cj || a[k].shift != b[k].shift) return false;
    return true;
  };
  const auto narrow_pairs = sp.leaf_pairs(narrow);
  selections_that_removed += narrow_pairs.size() < pairs.size();  // (few leaves: often none)
  BOOST_TEST(same(sp.pairs_among(pairs, narrow), narrow_pairs));
  std::vector<std::uint8_t> active(sp.cells().size(), 0);
  std::bernoulli_distribution pick(0.3);
  for (auto l : sp.leaves())
    if (pick(rng))
      for (auto k = l; k != space::kNoCell && !active[std::size_t(k)]; k = sp.cells()[k].parent) active[std::size_t(k)] = 1;
  const auto active_narrow = sp.leaf_pairs(narrow, true, active);
  BOOST_TEST(active_narrow.size() < narrow_pairs.size());
  BOOST_TEST(same(sp.pairs_among(sp.leaf_pairs([&](const space::Cell& c) { return factor * c.h_max; }, true, active), narrow),
                  active_narrow));
  return sp.leaves().size();
}

}  // namespace

BOOST_AUTO_TEST_CASE(cell_pairs_find_exactly_the_brute_force_neighbours) {
  unsigned seed = 1;
  for (int dim : {1, 2, 3})
    for (bool periodic : {true, false})
      for (Layout layout : {Layout::random, Layout::clustered, Layout::lattice}) {
        const std::size_t n = dim == 1 ? 400 : (dim == 2 ? 1500 : 3000);
        check_completeness({dim, periodic, layout, n}, seed++);
      }
  BOOST_TEST(selections_that_removed >= 6);
}

// One particle whose support reaches across most of the box (a sparse halo's) makes the top
// grid a single cell; the cells below still split by the typical particle (the median support
// radius, Space::split_cell), and the pairs found by the cells' bounding boxes and largest
// smoothing lengths are still exactly the brute-force neighbours, the giant's included. Were
// the largest radius to decide the split, the box would be one leaf of every particle.
BOOST_AUTO_TEST_CASE(one_very_large_smoothing_length_leaves_the_cells_split_and_the_pairs_exact) {
  unsigned seed = 101;
  for (int dim : {2, 3})
    for (Layout layout : {Layout::random, Layout::clustered, Layout::lattice}) {
      const std::size_t n = dim == 2 ? 1500 : 3000;
      const std::size_t leaves = check_completeness({dim, false, layout, n, 0.3}, seed++);
      // Children at least two median supports wide (1.6 spacings on the lattice: 3.2): at
      // most (1 / 0.23)^3, 64, leaves in 3D and more than n / 128 (a largest-radius rule
      // leaves the one top cell whole: a single leaf).
      BOOST_TEST(leaves > n / 128, "dim " << dim << " layout " << int(layout) << ": " << leaves << " leaves");
    }
}

BOOST_AUTO_TEST_CASE(particles_of_a_cell_are_contiguous_and_inside_it) {
  std::mt19937_64 rng(7);
  auto p = make_particles({3, false, Layout::clustered, 5000}, rng);
  space::SpaceSettings set;
  set.periodic = false;
  set.cell_split_size = 50;
  space::Space sp(set);
  sp.rebuild(p, 0.01);
  std::size_t covered = 0;
  for (auto l : sp.leaves()) {
    const auto& c = sp.cells()[l];
    covered += c.count[0];
    for (std::size_t i = c.first[0]; i < c.first[0] + c.count[0]; ++i)
      for (int d = 0; d < 3; ++d) {
        const double x = p.gas().data<double>(Field::coordinates, d)[i];
        BOOST_TEST(x >= c.loc[d]);
        BOOST_TEST(x <= c.loc[d] + c.width[d]);
      }
    BOOST_TEST(c.count[0] <= 50u);
  }
  BOOST_TEST(covered == p.gas().size());
  // Ids are a permutation: nothing lost, nothing duplicated.
  std::set<std::uint64_t> ids(p.gas().data<std::uint64_t>(Field::particle_ids),
                              p.gas().data<std::uint64_t>(Field::particle_ids) + p.gas().size());
  BOOST_TEST(ids.size() == p.gas().size());
}

BOOST_AUTO_TEST_CASE(coincident_particles_do_not_recurse_forever) {
  scene::ModuleSet m;
  m.self_gravity = true;
  auto p = particles::Particles::for_modules(m);
  p.collisionless().resize(1000);  // all at the origin
  space::SpaceSettings set;
  set.periodic = false;
  set.cell_split_size = 10;
  space::Space sp(set);
  sp.rebuild(p, 0);
  std::size_t covered = 0;
  for (auto l : sp.leaves()) covered += sp.cells()[l].size();
  BOOST_TEST(covered == 1000u);
}
