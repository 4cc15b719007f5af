// banyan partition: the domain decomposition a run over many ranks would use, without running
// it. Loads the scene's initial conditions, builds the space as the engine does, partitions its
// top-level cells with METIS for each rank count, and reports cut, balance and the bytes each
// rank would receive per step.
#include "domain/partition.h"

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <optional>
#include <sstream>

#include "app/commands/commands.h"
#include "app/commands/options.h"
#include "domain/scene_graph.h"
#include "ics/initial_conditions.h"

namespace banyan::app {

namespace {

const char* kPartitionHelp =
    "usage: banyan partition SCENE.yml --ranks N1,N2,... [-P Section:key:value ...] [--csv FILE]\n"
    "                        [--edges tasks|work|product|sum] [--method auto|kway|recursive]\n"
    "                        [--objective cut|volume] [--ufactor U] [--top-cells N] [--contiguous]\n"
    "                        [--quiet]\n"
    "  Partitions the scene's top-level cells over each number of MPI ranks with METIS, as a run\n"
    "  would (no physics is run): loads the initial conditions, builds the space as the engine\n"
    "  does, weights each top cell by its particle count and each pair of neighbouring top cells\n"
    "  by their pair interactions, and prints one row per rank count (also to --csv FILE):\n"
    "    ranks, top_cells, nonempty_cells, method, objective, edge_cut (in METIS's integer\n"
    "    weights; METIS's own figure, checked against the recomputed one),\n"
    "    cut_fraction (cut edge weight / all), imbalance (max rank weight / mean),\n"
    "    particles_max, particles_mean, cells_max, cells_mean, bytes_max, bytes_mean (bytes a rank\n"
    "    receives per step: particles of the foreign top cells next to its own, 130 B per gas\n"
    "    particle for the density, force and limiter loops, 32 B per particle for near-field\n"
    "    gravity, and the top-level multipoles of every foreign top cell), multipole_bytes_max\n"
    "    (that collective's share), slab_cut_fraction and\n"
    "    slab_bytes_max (the same for a naive x-ordered split), seconds (METIS's time).\n"
    "  --edges     tasks (default with hydro): leaf-pair tasks between the two cells (the SPH\n"
    "              search); work: sum of n_a n_b over those pairs; product: n_i n_j; sum (default\n"
    "              without hydro): n_i + n_j. Weights growing as n^2 (work, product) keep dense\n"
    "              cells together and cannot be balanced past ~100 ranks on clustered inputs\n"
    "  --method and --objective take comma lists: one row per rank count for each pair.\n"
    "  --objective cut (default): METIS minimises the weighted edge cut; volume: the total\n"
    "              communication volume (particles of each cell times the foreign ranks next to it;\n"
    "              k-way only)\n"
    "  --ufactor   METIS's imbalance tolerance, (1 + U/1000); default 30\n"
    "  --top-cells largest number of top-level cells per dimension (default 32, the engine's)\n"
    "  --contiguous  ask METIS (k-way) for contiguous parts\n"
    "  Exit 2 when a rank count exceeds the top cells holding particles (the counts are named).\n";

std::vector<int> parse_ranks(const std::string& text) {
  std::vector<int> out;
  std::stringstream ss(text);
  std::string item;
  while (std::getline(ss, item, ',')) {
    try {
      std::size_t used = 0;
      const int n = std::stoi(item, &used);
      if (used != item.size() || n < 1) throw std::invalid_argument(item);
      out.push_back(n);
    } catch (const std::exception&) {
      throw InputError("banyan partition: --ranks needs positive integers separated by commas, got '" + item +
                       "'");
    }
  }
  if (out.empty()) throw InputError("banyan partition: --ranks needs at least one rank count");
  return out;
}

std::vector<std::string> split_list(const std::string& text) {
  std::vector<std::string> out;
  std::stringstream ss(text);
  std::string item;
  while (std::getline(ss, item, ',')) out.push_back(item);
  return out;
}

std::string fixed(double v, int digits) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.*f", digits, v);
  return buf;
}

std::string sci(double v) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.4g", v);
  return buf;
}

}  // namespace

int command_partition(const std::vector<std::string>& args) {
  OptionReader opt(args, "partition");
  std::string scene_file, csv_file, edges_name, method_names = "auto", objective_names = "cut";
  std::vector<std::string> overrides;
  std::vector<int> ranks;
  int ufactor = 30, top_cells = 0;
  bool contiguous = false, quiet = false;
  while (!opt.done()) {
    auto a = opt.next();
    if (a == "--help" || a == "-h") {
      std::cout << kPartitionHelp;
      return 0;
    } else if (a == "-P") {
      overrides.push_back(opt.value(a));
    } else if (a == "--ranks") {
      ranks = parse_ranks(opt.value(a));
    } else if (a == "--csv") {
      csv_file = opt.value(a);
    } else if (a == "--edges") {
      edges_name = opt.value(a);
    } else if (a == "--method") {
      method_names = opt.value(a);
    } else if (a == "--objective") {
      objective_names = opt.value(a);
    } else if (a == "--ufactor") {
      ufactor = opt.int_value(a);
      if (ufactor < 1) throw InputError("banyan partition: --ufactor must be >= 1");
    } else if (a == "--top-cells") {
      top_cells = opt.int_value(a);
      if (top_cells < 1) throw InputError("banyan partition: --top-cells must be >= 1");
    } else if (a == "--contiguous") {
      contiguous = true;
    } else if (a == "--quiet") {
      quiet = true;
    } else if (!a.empty() && a[0] == '-') {
      opt.unknown(a);
    } else if (scene_file.empty()) {
      scene_file = a;
    } else {
      throw InputError("banyan partition: more than one scene given");
    }
  }
  if (scene_file.empty()) throw InputError("banyan partition: no scene file given (banyan partition --help)");
  if (ranks.empty()) throw InputError("banyan partition: no rank counts given (--ranks 2,4,8)");
  // Every (method, objective) of the lists, in the order given.
  std::vector<std::pair<domain::PartitionMethod, domain::PartitionOptions::Objective>> variants;
  domain::EdgeWeighting edges = domain::EdgeWeighting::count_product;
  try {
    if (!edges_name.empty()) edges = domain::edge_weighting_from(edges_name);
    for (const auto& m : split_list(method_names))
      for (const auto& o : split_list(objective_names)) {
        if (o != "cut" && o != "volume")
          throw std::invalid_argument("objective '" + o + "' is not cut or volume");
        const auto method = domain::partition_method_from(m);
        const auto objective = o == "cut" ? domain::PartitionOptions::Objective::cut
                                          : domain::PartitionOptions::Objective::volume;
        if (method == domain::PartitionMethod::recursive && o == "volume")
          throw std::invalid_argument("--objective volume needs --method kway or auto");
        variants.emplace_back(method, objective);
      }
  } catch (const std::invalid_argument& e) {
    throw InputError(std::string("banyan partition: ") + e.what());
  }

  auto scene = scene::Scene::load(scene_file, overrides);
  std::vector<std::string> warnings;
  const auto t_load = std::chrono::steady_clock::now();
  auto particles = ics::load_initial_conditions(scene, &warnings);
  for (const auto& w : warnings) std::cerr << "warning: " << w << "\n";

  const auto built = domain::scene_graph(scene, particles,
                                         edges_name.empty() ? std::nullopt : std::optional(edges), top_cells);
  const auto& space = built.space;
  const auto& graph = built.graph;
  const double setup_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t_load).count();
  const domain::ExchangeModel model = domain::exchange_model(scene);

  const auto dims = space.top_dims();
  const std::size_t non_empty = graph.non_empty_cells();
  for (int n : ranks)
    if (std::size_t(n) > non_empty)
      throw InputError("banyan partition: " + std::to_string(n) + " ranks exceed the " +
                       std::to_string(non_empty) + " top cells holding particles (of " +
                       std::to_string(graph.cells()) + ", grid " + std::to_string(dims[0]) + "x" +
                       std::to_string(dims[1]) + "x" + std::to_string(dims[2]) +
                       "); use fewer ranks, or more top cells (--top-cells)");

  std::ostringstream head;
  head << "# banyan partition " << scene_file << ": " << particles.gas().size() << " gas, "
       << particles.collisionless().size() << " collisionless; top grid " << dims[0] << "x" << dims[1] << "x"
       << dims[2] << " (" << graph.cells() << " cells, " << non_empty << " with particles), "
       << (space.settings().periodic ? "periodic" : "open") << ", interaction radius "
       << sci(built.interaction_radius) << ", " << space.leaves().size() << " leaves; edges "
       << domain::name_of(built.edges) << "; bytes per particle: gas " << model.gas_bytes << ", gravity "
       << model.gravity_bytes << ", per top multipole " << model.multipole_bytes << "; setup "
       << fixed(setup_s, 1) << " s\n";
  const std::string columns =
      "ranks,top_cells,nonempty_cells,method,objective,edge_cut,cut_fraction,imbalance,"
      "particles_max,particles_mean,cells_max,cells_mean,bytes_max,bytes_mean,multipole_bytes_max,"
      "slab_cut_fraction,slab_bytes_max,seconds";
  std::ostringstream csv;
  csv << columns << "\n";
  if (!quiet) std::cout << head.str() << columns << std::endl;

  for (const auto& [method, objective] : variants)
    for (int n : ranks) {
      domain::PartitionOptions o;
      o.nparts = n;
      o.method = method;
      o.ufactor = ufactor;
      o.contiguous = contiguous;
      o.objective = objective;
      const auto t0 = std::chrono::steady_clock::now();
      const auto p = domain::partition(graph, o);
      const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      const auto x = domain::exchange_estimate(graph, p.owner, n, model);
      const auto slab = domain::slab_owners(graph, n);
      const auto slab_report = domain::evaluate(graph, slab, n);
      const auto slab_x = domain::exchange_estimate(graph, slab, n, model);
      const auto& r = p.report;
      std::int64_t pmax = 0, psum = 0, cmax = 0, csum = 0;
      for (int k = 0; k < n; ++k) {
        pmax = std::max(pmax, r.part_particles[k]);
        psum += r.part_particles[k];
        cmax = std::max(cmax, r.part_cells[k]);
        csum += r.part_cells[k];
      }
      std::ostringstream row;
      row << n << "," << graph.cells() << "," << non_empty << "," << r.method << "," << r.objective << ","
          << r.edge_cut << "," << sci(r.cut_fraction) << "," << fixed(r.imbalance, 4) << "," << pmax << ","
          << sci(double(psum) / n) << "," << cmax << "," << sci(double(csum) / n) << "," << sci(x.max_bytes)
          << "," << sci(x.mean_bytes) << ","
          << sci(*std::max_element(x.multipole_bytes.begin(), x.multipole_bytes.end())) << ","
          << sci(slab_report.cut_fraction) << "," << sci(slab_x.max_bytes) << "," << fixed(seconds, 3);
      csv << row.str() << "\n";
      if (!quiet) std::cout << row.str() << std::endl;
    }
  if (!csv_file.empty()) {
    std::ofstream f(csv_file, std::ios::trunc);
    if (!f) throw InputError("banyan partition: cannot write " + csv_file);
    f << head.str() << csv.str();
  }
  return 0;
}

}  // namespace banyan::app
