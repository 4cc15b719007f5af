// The METIS domain decomposition of the top-level cells (src/domain/partition.h): owners,
// reported cut and balance against recomputed ones, the error cases, determinism, METIS against
// a naive split on a clustered input, the repartition trigger and the bytes-per-rank estimate.
#define BOOST_TEST_MODULE domain
#include <boost/test/unit_test.hpp>
#include <cmath>
#include <numeric>
#include <set>

#include "base/error.h"
#include "domain/partition.h"
#include "domain/scene_graph.h"
#include "ics/initial_conditions.h"
#include "support/test_support.h"

using namespace banyan;
using namespace banyan::domain;

namespace {

/// n^3 periodic grid with `per_cell` particles in each cell (a uniform lattice).
CellGraph uniform_grid(int n, std::int64_t per_cell) {
  std::vector<std::int64_t> counts(std::size_t(n) * n * n, per_cell);
  return grid_graph({n, n, n}, 3, true, counts);
}

/// n^3 periodic grid of counts: a uniform background of 5 per cell plus six Gaussian clumps
/// (sigma 1.5 cells, 4e4 particles each) at fixed positions.
CellGraph clustered_grid(int n) {
  const double centres[6][3] = {{3.2, 4.1, 5.0},    {17.5, 6.2, 19.1}, {9.8, 18.3, 2.7},
                                {20.4, 20.9, 11.6}, {5.5, 13.0, 16.2}, {14.1, 11.7, 8.8}};
  std::vector<std::int64_t> counts(std::size_t(n) * n * n, 5);
  const double sigma = 1.5;
  for (int k = 0; k < n; ++k)
    for (int j = 0; j < n; ++j)
      for (int i = 0; i < n; ++i) {
        double sum = 0;
        for (const auto& c : centres) {
          double r2 = 0;
          const double x[3] = {i + 0.5, j + 0.5, k + 0.5};
          for (int d = 0; d < 3; ++d) {
            double dx = std::fabs(x[d] - c[d]);
            dx = std::min(dx, n - dx);  // periodic
            r2 += dx * dx;
          }
          sum += 4e4 * std::exp(-r2 / (2 * sigma * sigma)) / std::pow(2 * M_PI * sigma * sigma, 1.5);
        }
        counts[std::size_t(i) + n * (std::size_t(j) + n * std::size_t(k))] += std::llround(sum);
      }
  return grid_graph({n, n, n}, 3, true, counts);
}

/// The Evrard sphere's top cells, as banyan run builds them.
SceneGraph evrard(int n) {
  auto scene = scene::Scene::load(testing::source_path("inputs/evrard.yml").string(),
                                  {"InitialConditions:n:" + std::to_string(n)});
  auto particles = ics::load_initial_conditions(scene);
  return scene_graph(scene, particles);
}

/// Checks what every partition must satisfy, recomputing the report's numbers here.
void check_partition(const CellGraph& g, const Partition& p, int nparts, const std::string& what) {
  BOOST_TEST_CONTEXT(what) {
    BOOST_TEST(p.owner.size() == g.cells());
    std::vector<double> weight(nparts, 0);
    std::vector<std::int64_t> particles(nparts, 0), cells(nparts, 0);
    for (std::size_t c = 0; c < g.cells(); ++c) {
      BOOST_REQUIRE(p.owner[c] >= 0);
      BOOST_REQUIRE(p.owner[c] < nparts);
      weight[p.owner[c]] += g.vertex_weight[c];
      particles[p.owner[c]] += g.particles(c);
      ++cells[p.owner[c]];
    }
    for (int r = 0; r < nparts; ++r) {
      BOOST_TEST(particles[r] > 0, "rank " << r << " has no particles");
      BOOST_TEST(p.report.part_weight[r] == weight[r]);
      BOOST_TEST(p.report.part_particles[r] == particles[r]);
      BOOST_TEST(p.report.part_cells[r] == cells[r]);
    }
    BOOST_TEST(std::accumulate(cells.begin(), cells.end(), std::int64_t(0)) == std::int64_t(g.cells()));
    // What METIS reported against the owners it returned (partition() checks this too).
    BOOST_TEST(p.report.moved_cells == 0);
    // (A result of the calls favouring the present borders: METIS's value is in the discounted
    // weights it saw.)
    if (!p.report.along_borders)
      BOOST_TEST(p.report.metis_objval ==
                 (p.report.objective == "volume" ? p.report.comm_volume : p.report.edge_cut));
    double cut = 0;
    for (std::size_t c = 0; c < g.cells(); ++c)
      for (auto e = g.offsets[c]; e < g.offsets[c + 1]; ++e)
        if (std::size_t(g.adjacency[e]) > c && p.owner[g.adjacency[e]] != p.owner[c]) cut += g.edge_weight[e];
    BOOST_TEST(p.report.cut_weight == cut, boost::test_tools::tolerance(1e-12));
    if (p.report.edge_weight_scale == 1) BOOST_TEST(double(p.report.edge_cut) >= cut);  // weights raised to 1
    const double mean = std::accumulate(weight.begin(), weight.end(), 0.0) / nparts;
    BOOST_TEST(p.report.imbalance == *std::max_element(weight.begin(), weight.end()) / mean,
               boost::test_tools::tolerance(1e-12));
    BOOST_TEST(p.report.metis_imbalance <= p.report.imbalance_tolerance);
    BOOST_TEST_MESSAGE(what << ": method " << p.report.method << ", cut " << p.report.edge_cut << " ("
                            << p.report.cut_fraction << " of the edge weight), imbalance "
                            << p.report.imbalance << " (tolerance " << p.report.imbalance_tolerance << ")");
  }
}

}  // namespace

BOOST_AUTO_TEST_CASE(grid_graph_is_the_pair_stencil) {
  // Periodic 4^3: 26 distinct neighbours each; open: corners 7, interior 26.
  const auto p = uniform_grid(4, 1);
  for (std::size_t c = 0; c < p.cells(); ++c) BOOST_TEST(p.offsets[c + 1] - p.offsets[c] == 26);
  std::vector<std::int64_t> ones(64, 1);
  const auto o = grid_graph({4, 4, 4}, 3, false, ones);
  BOOST_TEST(o.offsets[1] - o.offsets[0] == 7);
  const std::size_t interior = 1 + 4 * (1 + 4 * 1);
  BOOST_TEST(o.offsets[interior + 1] - o.offsets[interior] == 26);
  // Periodic 3 per side: i-1 and i+1 are distinct cells, so still 26; symmetric weights.
  const auto three = uniform_grid(3, 2);
  for (std::size_t c = 0; c < three.cells(); ++c) {
    BOOST_TEST(three.offsets[c + 1] - three.offsets[c] == 26);
    for (auto e = three.offsets[c]; e < three.offsets[c + 1]; ++e) BOOST_TEST(three.edge_weight[e] == 4.0);
  }
  // 2D: 8 neighbours.
  std::vector<std::int64_t> sq(25, 1);
  const auto g2 = grid_graph({5, 5, 1}, 2, true, sq);
  BOOST_TEST(g2.offsets[1] - g2.offsets[0] == 8);
}

BOOST_AUTO_TEST_CASE(every_top_cell_has_one_owner_and_no_rank_is_empty_uniform_lattice) {
  const auto g = uniform_grid(12, 40);  // 1728 cells
  for (int n : {2, 3, 4, 8, 64}) {
    const auto p = partition(g, {.nparts = n});
    check_partition(g, p, n, "uniform 12^3, " + std::to_string(n) + " ranks");
  }
}

BOOST_AUTO_TEST_CASE(a_second_weight_is_balanced_as_well_as_the_first) {
  // A uniform lattice (40 particles a cell) whose work sits in a ball of radius 3 cells about
  // (3.5, 3.5, 3.5) (100 a cell inside, 1 outside): a blast's hot centre on its deep time bins.
  // Balancing the particles alone leaves the ball where the cut falls; with the ball's work as
  // the second constraint each rank holds its share of both, within METIS's tolerance plus
  // one cell's weight (imbalance_tolerance: 1.03 plus one ball cell, 100 of the ~11 000 in all,
  // over the mean part).
  auto g = uniform_grid(12, 40);
  g.second_weight.assign(g.cells(), 1.0);
  for (int k = 0; k < 12; ++k)
    for (int j = 0; j < 12; ++j)
      for (int i = 0; i < 12; ++i)
        if (std::hypot(i + 0.5 - 3.5, j + 0.5 - 3.5, k + 0.5 - 3.5) < 3)
          g.second_weight[std::size_t(i) + 12 * (std::size_t(j) + 12 * std::size_t(k))] = 100;
  auto one = g;
  one.second_weight.clear();
  for (int n : {2, 3, 4, 8}) {
    const auto p = partition(g, {.nparts = n});
    check_partition(g, p, n, "two constraints, " + std::to_string(n) + " ranks");
    std::vector<double> second(std::size_t(n), 0);
    for (std::size_t c = 0; c < g.cells(); ++c) second[std::size_t(p.owner[c])] += g.second_weight[c];
    const double mean = std::accumulate(second.begin(), second.end(), 0.0) / n;
    const double second_imbalance = *std::max_element(second.begin(), second.end()) / mean;
    BOOST_TEST(p.report.second_imbalance == second_imbalance, boost::test_tools::tolerance(1e-12));
    BOOST_TEST(p.report.metis_imbalance >= std::max(p.report.imbalance, second_imbalance) - 1e-12);
    BOOST_TEST(second_imbalance <= p.report.imbalance_tolerance, n << " ranks");
    // The first constraint alone, for the record (METIS may or may not cut the ball).
    const auto q = partition(one, {.nparts = n});
    std::vector<double> alone(std::size_t(n), 0);
    for (std::size_t c = 0; c < g.cells(); ++c) alone[std::size_t(q.owner[c])] += g.second_weight[c];
    BOOST_TEST_MESSAGE(n << " ranks: the ball's work max/mean " << second_imbalance << " with it as a constraint, "
                         << *std::max_element(alone.begin(), alone.end()) / mean << " without");
    BOOST_TEST(q.report.second_imbalance == 1);
  }
}

BOOST_AUTO_TEST_CASE(every_top_cell_has_one_owner_and_no_rank_is_empty_evrard_sphere) {
  const auto s = evrard(20000);
  const auto& g = s.graph;
  BOOST_TEST_MESSAGE("Evrard 20000: top grid " << s.space.top_dims()[0] << "^3, " << g.non_empty_cells()
                                               << " of " << g.cells() << " cells hold particles");
  BOOST_TEST(g.non_empty_cells() < g.cells());  // a sphere in a cube: empty corners
  for (int n : {2, 3, 4, 8}) {
    const auto p = partition(g, {.nparts = n});
    check_partition(g, p, n, "Evrard 20000, " + std::to_string(n) + " ranks");
  }
}

BOOST_AUTO_TEST_CASE(graph_of_space_is_symmetric_and_counts_every_particle) {
  auto scene =
      scene::Scene::load(testing::source_path("inputs/evrard.yml").string(), {"InitialConditions:n:20000"});
  for (auto edges : {EdgeWeighting::pair_tasks, EdgeWeighting::pair_work, EdgeWeighting::count_product,
                     EdgeWeighting::count_sum}) {
    BOOST_TEST_CONTEXT(name_of(edges)) {
      auto particles = ics::load_initial_conditions(scene);
      const auto s = scene_graph(scene, particles, edges);
      const auto& g = s.graph;
      std::int64_t total = 0;
      for (std::size_t c = 0; c < g.cells(); ++c) {
        total += g.particles(c);
        for (auto e = g.offsets[c]; e < g.offsets[c + 1]; ++e) {
          const auto n = g.adjacency[e];
          const auto first = g.adjacency.begin() + g.offsets[n],
                     last = g.adjacency.begin() + g.offsets[n + 1];
          const auto back = std::lower_bound(first, last, std::int32_t(c));
          BOOST_REQUIRE(back != last);
          BOOST_TEST(g.edge_weight[std::size_t(back - g.adjacency.begin())] == g.edge_weight[e]);
          if (edges == EdgeWeighting::pair_tasks)
            BOOST_TEST(g.edge_weight[e] == std::floor(g.edge_weight[e]));
          if (edges == EdgeWeighting::count_sum)
            BOOST_TEST(g.edge_weight[e] == double(g.particles(c) + g.particles(n)));
        }
      }
      BOOST_TEST(total == 20000);
      BOOST_TEST(g.total_edge_weight() > 0);
    }
  }
  // The default with hydro: pair tasks.
  auto particles = ics::load_initial_conditions(scene);
  BOOST_TEST((scene_graph(scene, particles).edges == EdgeWeighting::pair_tasks));
}

BOOST_AUTO_TEST_CASE(one_rank_gives_every_cell_to_rank_0_with_cut_0) {
  const auto g = clustered_grid(24);
  const auto p = partition(g, {.nparts = 1});
  BOOST_TEST(p.report.method == "single");
  BOOST_TEST(p.report.metis_calls == 0);
  BOOST_TEST(std::all_of(p.owner.begin(), p.owner.end(), [](std::int32_t o) { return o == 0; }));
  BOOST_TEST(p.report.edge_cut == 0);
  BOOST_TEST(p.report.cut_weight == 0);
  BOOST_TEST(p.report.imbalance == 1);
}

BOOST_AUTO_TEST_CASE(more_ranks_than_non_empty_cells_is_an_error_naming_the_counts) {
  std::vector<std::int64_t> counts(27, 0);
  counts[0] = 10, counts[13] = 5, counts[26] = 7;  // 3 of 27 cells hold particles
  const auto g = grid_graph({3, 3, 3}, 3, true, counts);
  // As many ranks as cells with particles: each gets one (the empty cells weigh 1, the others
  // are scaled up so that the 24 empty ones do not count).
  const auto p = partition(g, {.nparts = 3});
  check_partition(g, p, 3, "3 non-empty cells, 3 ranks");
  BOOST_TEST(p.report.vertex_weight_scale > 1);
  try {
    partition(g, {.nparts = 4});
    BOOST_FAIL("no error for 4 ranks on 3 non-empty cells");
  } catch (const InputError& e) {
    const std::string m = e.what();
    BOOST_TEST(m.find("27 top cells") != std::string::npos, m);
    BOOST_TEST(m.find("3 holding particles") != std::string::npos, m);
    BOOST_TEST(m.find("4 ranks") != std::string::npos, m);
  }
  BOOST_CHECK_THROW(partition(g, {.nparts = 0}), InputError);
}

BOOST_AUTO_TEST_CASE(empty_cells_get_an_owner) {
  // Half the cells empty (a slab of particles): they weigh 1 for METIS and still get owners.
  std::vector<std::int64_t> counts(16 * 16 * 16, 0);
  for (int k = 0; k < 16; ++k)
    for (int j = 0; j < 16; ++j)
      for (int i = 0; i < 8; ++i) counts[i + 16 * (j + 16 * k)] = 100;
  const auto g = grid_graph({16, 16, 16}, 3, true, counts);
  for (int n : {2, 5, 16})
    check_partition(g, partition(g, {.nparts = n}), n, "half-empty, " + std::to_string(n));
}

BOOST_AUTO_TEST_CASE(metis_errors_become_exceptions) {
  const auto g = uniform_grid(6, 10);
  // An unbalance tolerance METIS refuses (ufactor must be positive): METIS_ERROR_INPUT.
  try {
    partition(g, {.nparts = 4, .method = PartitionMethod::kway, .ufactor = -5});
    BOOST_FAIL("no error from METIS for ufactor -5");
  } catch (const PartitionError& e) {
    const std::string m = e.what();
    BOOST_TEST(m.find("METIS_PartGraphKway returned METIS_ERROR_INPUT") != std::string::npos, m);
    BOOST_TEST(m.find("216 top cells") != std::string::npos, m);
  }
}

BOOST_AUTO_TEST_CASE(same_input_gives_the_same_owners) {
  const auto g = clustered_grid(24);
  for (int n : {3, 8, 100}) {
    const auto a = partition(g, {.nparts = n});
    const auto b = partition(g, {.nparts = n});
    BOOST_TEST(a.owner == b.owner);
    BOOST_TEST(a.report.edge_cut == b.report.edge_cut);
  }
}

BOOST_AUTO_TEST_CASE(clustered_input_cuts_less_than_a_slab_split) {
  // Six Gaussian clumps in a 24^3 periodic grid; the slab split orders cells by x, then y, z.
  const auto g = clustered_grid(24);
  ExchangeModel hydro;
  hydro.gravity_bytes = 0;
  for (int n : {4, 8, 16, 64}) {
    const auto p = partition(g, {.nparts = n});
    check_partition(g, p, n, "clustered 24^3, " + std::to_string(n) + " ranks");
    const auto slab = slab_owners(g, n);
    const auto s = evaluate(g, slab, n);
    BOOST_TEST_MESSAGE("clustered 24^3, " << n << " ranks: METIS cut fraction " << p.report.cut_fraction
                                          << ", imbalance " << p.report.imbalance << "; slab cut fraction "
                                          << s.cut_fraction << ", imbalance " << s.imbalance);
    BOOST_TEST(p.report.cut_fraction < (n <= 8 ? 0.2 : 0.85) * s.cut_fraction);
    // Minimising the communication volume instead: fewer bytes than the slabs, in total.
    const auto v = partition(g, {.nparts = n, .objective = PartitionOptions::Objective::volume});
    check_partition(g, v, n, "clustered 24^3, volume, " + std::to_string(n) + " ranks");
    const auto xv = exchange_estimate(g, v.owner, n, hydro), xs = exchange_estimate(g, slab, n, hydro);
    BOOST_TEST_MESSAGE("  bytes per rank, volume objective: mean " << xv.mean_bytes << " max " << xv.max_bytes
                                                                   << "; slab mean " << xs.mean_bytes
                                                                   << " max " << xs.max_bytes);
    BOOST_TEST(xv.mean_bytes < xs.mean_bytes);
    // No empty cell here: the bytes received, over 130, sum to METIS's volume.
    BOOST_TEST(xv.mean_bytes * n / 130 == double(v.report.comm_volume), boost::test_tools::tolerance(1e-12));
  }
}

BOOST_AUTO_TEST_CASE(automatic_method_tries_recursive_bisection_for_few_ranks) {
  const auto g = clustered_grid(24);
  for (int n : {2, 4, 8}) {
    const auto k = partition(g, {.nparts = n, .method = PartitionMethod::kway});
    const auto r = partition(g, {.nparts = n, .method = PartitionMethod::recursive});
    const auto a = partition(g, {.nparts = n});
    check_partition(g, r, n, "recursive " + std::to_string(n));
    BOOST_TEST(a.report.edge_cut <= std::max(k.report.edge_cut, r.report.edge_cut));
    BOOST_TEST((a.owner == k.owner || a.owner == r.owner));
    BOOST_TEST_MESSAGE(n << " ranks: kway cut " << k.report.edge_cut << " imbalance "
                         << k.report.metis_imbalance << ", recursive cut " << r.report.edge_cut
                         << " imbalance " << r.report.metis_imbalance << " -> " << a.report.method);
  }
  // Above 8 ranks: k-way only.
  BOOST_TEST(partition(g, {.nparts = 9}).report.method == "kway");
}

BOOST_AUTO_TEST_CASE(a_runner_that_makes_the_metis_calls_elsewhere_gives_the_same_partition) {
  // The engine makes partition()'s METIS calls on different ranks at once: a runner given the
  // calls. Here one that makes them in reverse order and counts them; the owners and the report
  // must be those of the calls made here in order, whatever order they ran in.
  const auto g = clustered_grid(24);
  for (int n : {2, 4, 9}) {
    std::size_t made = 0, batches = 0;
    const MetisRunner reverse = [&](std::size_t calls, const std::function<MetisResult(std::size_t)>& call) {
      std::vector<MetisResult> out(calls);
      for (std::size_t i = calls; i-- > 0;) out[i] = call(i);
      made += calls, ++batches;
      return out;
    };
    const auto here = partition(g, {.nparts = n});
    const auto there = partition(g, {.nparts = n}, reverse);
    BOOST_TEST(there.owner == here.owner, n << " ranks");
    BOOST_TEST(there.report.method == here.report.method);
    BOOST_TEST(there.report.edge_cut == here.report.edge_cut);
    BOOST_TEST(there.report.metis_objval == here.report.metis_objval);
    BOOST_TEST(there.report.metis_calls == here.report.metis_calls);
    // Up to 8 ranks k-way and recursive bisection in one batch (balanced here: no extra seeds).
    BOOST_TEST(made == std::size_t(here.report.metis_calls));
    BOOST_TEST(batches == 1u);
    BOOST_TEST(made == (n <= 8 ? 2u : 1u));
  }
  // A runner that loses a result is refused, not read past its end.
  const MetisRunner lossy = [](std::size_t calls, const std::function<MetisResult(std::size_t)>& call) {
    std::vector<MetisResult> out;
    for (std::size_t i = 0; i + 1 < calls; ++i) out.push_back(call(i));
    return out;
  };
  BOOST_CHECK_THROW(partition(g, {.nparts = 2}, lossy), PartitionError);
  // A failing call's PartitionError reaches the caller through the runner.
  const MetisRunner pass = [](std::size_t calls, const std::function<MetisResult(std::size_t)>& call) {
    std::vector<MetisResult> out;
    for (std::size_t i = 0; i < calls; ++i) out.push_back(call(i));
    return out;
  };
  BOOST_CHECK_THROW(partition(g, {.nparts = 4, .method = PartitionMethod::kway, .ufactor = -5}, pass),
                    PartitionError);
}

BOOST_AUTO_TEST_CASE(a_repartition_leaves_the_particles_where_they_are_when_that_cuts_as_little) {
  // A uniform 8^3 box (open: the three plane cuts through its middle cut the same): held in two
  // halves along one axis, rank 1 the lower half. A fresh METIS partition cuts it along an axis
  // of its own and would move half the particles for the other two; with the holders given,
  // every axis's halves must come back as they are held, numbered after their holders.
  const int n = 8;
  const auto g = grid_graph({n, n, n}, 3, false, std::vector<std::int64_t>(std::size_t(n * n * n), 100));
  const auto fresh = partition(g, {.nparts = 2});
  check_partition(g, fresh, 2, "fresh");
  const std::int64_t total = 100 * n * n * n;
  for (int axis = 0; axis < 3; ++axis) {
    std::vector<std::int32_t> holder(g.cells());
    for (std::size_t c = 0; c < g.cells(); ++c) {
      const int idx[3] = {int(c % n), int(c / n % n), int(c / (n * n))};
      holder[c] = idx[axis] < n / 2 ? 1 : 0;
    }
    const std::vector<std::int64_t> held(g.cells(), 100);
    const auto p = partition(g, {.nparts = 2, .holder = holder, .held = held});
    check_partition(g, p, 2, "held along axis " + std::to_string(axis));
    BOOST_TEST(p.owner == holder, "axis " << axis);
    BOOST_TEST(p.report.kept_particles == total);
    BOOST_TEST(p.report.metis_calls == 4);  // k-way and recursive, on either graph
    BOOST_TEST(double(p.report.edge_cut) <= double(fresh.report.edge_cut) * (1 + kKeepCutTolerance));
  }
  // Borders that cut far more than a fresh partition (a checkerboard) are not kept: the result
  // is the fresh one's cut within the tolerance, and balanced.
  std::vector<std::int32_t> checker(g.cells());
  for (std::size_t c = 0; c < g.cells(); ++c) checker[c] = std::int32_t((c % n + c / n % n + c / (n * n)) % 2);
  const std::vector<std::int64_t> held(g.cells(), 100);
  const auto p = partition(g, {.nparts = 2, .holder = checker, .held = held});
  check_partition(g, p, 2, "checkerboard holders");
  BOOST_TEST(double(p.report.edge_cut) <= double(fresh.report.edge_cut) * (1 + kKeepCutTolerance));
  BOOST_TEST(p.report.kept_particles < total * 3 / 4);
  // Holders of the wrong size or outside the ranks are refused.
  BOOST_CHECK_THROW(partition(g, {.nparts = 2, .holder = std::span(checker).first(10), .held = held}),
                    std::invalid_argument);
  std::vector<std::int32_t> bad = checker;
  bad[3] = 2;
  BOOST_CHECK_THROW(partition(g, {.nparts = 2, .holder = bad, .held = held}), std::invalid_argument);
}

BOOST_AUTO_TEST_CASE(real_valued_weights_are_scaled_into_metis_range) {
  // Measured costs in seconds (tiny, not integers) and huge edge products: scaled, same owners
  // as the weights times a constant.
  auto g = clustered_grid(16);
  for (auto& w : g.vertex_weight) w *= 1.7e-6;
  const auto p = partition(g, {.nparts = 8});
  check_partition(g, p, 8, "costs in seconds");
  BOOST_TEST(p.report.vertex_weight_scale > 1);
  auto h = g;
  for (auto& w : h.vertex_weight) w *= 3;
  BOOST_TEST(partition(h, {.nparts = 8}).owner == p.owner);
}

BOOST_AUTO_TEST_CASE(repartition_follows_swifts_trigger) {
  // (max - min) / mean > threshold (SWIFT's DomainDecomposition:trigger, default 0.05).
  const std::vector<double> even{1.0, 1.01, 0.99, 1.0};
  const auto a = decide_repartition(even);
  BOOST_TEST(!a.repartition);
  BOOST_TEST(a.balance == 0.02, boost::test_tools::tolerance(1e-12));
  const std::vector<double> skew{1.0, 1.2, 0.9, 0.9};  // mean 1: (1.2 - 0.9) / 1 = 0.3
  const auto b = decide_repartition(skew, 0.1);
  BOOST_TEST(b.repartition);
  BOOST_TEST(b.balance == 0.3, boost::test_tools::tolerance(1e-12));
  BOOST_TEST(b.max_over_mean == 1.2, boost::test_tools::tolerance(1e-12));
  BOOST_TEST(!decide_repartition(skew, 0.35).repartition);
  // Not after a step that updated too few particles (SWIFT's minfrac).
  BOOST_TEST(!decide_repartition(skew, 0.1, 0.5).repartition);
  BOOST_TEST(decide_repartition(skew, 0.1, 0.96).repartition);
  BOOST_TEST(!decide_repartition(std::vector<double>{}).repartition);
}

BOOST_AUTO_TEST_CASE(bytes_exchanged_count_each_foreign_stencil_cell_once) {
  // A 1D open row of 4 cells, owners 0 0 1 1: rank 0 receives cell 2, rank 1 cell 1.
  const std::vector<std::int64_t> gas{10, 20, 30, 40}, dm{1, 2, 3, 4};
  const auto g = grid_graph({4, 1, 1}, 1, false, gas, dm);
  const std::vector<std::int32_t> owner{0, 0, 1, 1};
  ExchangeModel m;
  m.multipole_bytes = multipole_bytes(2);
  BOOST_TEST(m.multipole_bytes == 8.0 * (5 + 20 + 5 + 4));
  const auto x = exchange_estimate(g, owner, 2, m);
  BOOST_TEST(x.foreign_cells[0] == 1);
  BOOST_TEST(x.hydro_bytes[0] == 130.0 * 30);
  BOOST_TEST(x.hydro_bytes[1] == 130.0 * 20);
  BOOST_TEST(x.gravity_bytes[0] == 32.0 * 33);
  BOOST_TEST(x.multipole_bytes[0] == 2 * m.multipole_bytes);
  BOOST_TEST(x.max_bytes == x.total_bytes[0]);
  // Periodic 3x3x3, one cell on rank 1: it receives the other 26 once each, whoever touches them.
  std::vector<std::int64_t> ones(27, 1);
  const auto c = grid_graph({3, 3, 3}, 3, true, ones);
  std::vector<std::int32_t> o(27, 0);
  o[13] = 1;
  ExchangeModel h;
  h.gravity_bytes = 0;
  const auto y = exchange_estimate(c, o, 2, h);
  BOOST_TEST(y.foreign_cells[1] == 26);
  BOOST_TEST(y.foreign_cells[0] == 1);
  BOOST_TEST(y.total_bytes[1] == 26 * 130.0);
}

BOOST_AUTO_TEST_CASE(parts_go_to_the_ranks_holding_most_of_them) {
  // Rows ranks, columns parts. The largest overlap first: rank 1 takes part 2 (90), then rank 0
  // part 1 (50; its 60 with part 2 is gone), rank 2 part 0 (20). A matching by each rank's
  // own best would give rank 0 part 2 as well: the greedy order is what makes it one-to-one.
  const std::vector<std::int64_t> overlap = {10, 50, 60,  //
                                             5,  0,  90,  //
                                             20, 30, 0};
  std::int64_t kept = -1;
  const auto rank_of_part = banyan::domain::ranks_of_parts(overlap, 3, &kept);
  BOOST_TEST(rank_of_part == (std::vector<std::int32_t>{2, 0, 1}), boost::test_tools::per_element());
  BOOST_TEST(kept == 90 + 50 + 20);
  BOOST_CHECK_THROW(banyan::domain::ranks_of_parts(std::span(overlap).first(8), 3), std::invalid_argument);
}
