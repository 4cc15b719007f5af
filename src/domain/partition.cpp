#include "domain/partition.h"

#include <metis.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>
#include <sstream>

#include "base/error.h"
#include "gravity/multipole.h"
#include "space/space.h"

namespace banyan::domain {

static_assert(sizeof(idx_t) == 4 || sizeof(idx_t) == 8, "METIS idx_t is 32 or 64 bits");

namespace {

/// Quantised totals stay below this: METIS sums weights in idx_t (32-bit on Debian).
constexpr double kWeightBudget = double(1 << 28);

std::string counts_text(std::size_t cells, std::size_t non_empty) {
  return std::to_string(cells) + " top cells (" + std::to_string(non_empty) + " holding particles)";
}

/// Weights as METIS's positive integers: kept as they are when they are integers summing to at
/// most kWeightBudget (particle counts), else scaled to that total; never below 1. With
/// `zero_share` > 0, scaled up (within the budget) until the weights raised from 0 to 1 add at
/// most that fraction of the total.
std::vector<idx_t> quantise(std::span<const double> w, double& scale, double zero_share = 0) {
  double sum = 0;
  std::size_t zeros = 0;
  bool integral = true;
  for (double x : w) {
    if (!(x >= 0) || !std::isfinite(x)) throw std::invalid_argument("weights must be finite and >= 0");
    sum += x;
    zeros += x == 0;
    integral = integral && x == std::floor(x);
  }
  scale = (integral && sum <= kWeightBudget) || sum == 0 ? 1.0 : kWeightBudget / sum;
  if (zero_share > 0 && zeros > 0 && sum > 0) {
    const double want = double(zeros) / (zero_share * sum * scale);
    if (want > 1) scale *= std::min(std::ceil(want), std::max(1.0, kWeightBudget / (sum * scale)));
  }
  std::vector<idx_t> q(w.size());
  for (std::size_t i = 0; i < w.size(); ++i)
    q[i] = static_cast<idx_t>(std::max<double>(1, std::llround(w[i] * scale)));
  return q;
}

const char* metis_code_text(int code) {
  switch (code) {
    case METIS_ERROR_INPUT:
      return "METIS_ERROR_INPUT (erroneous inputs or options)";
    case METIS_ERROR_MEMORY:
      return "METIS_ERROR_MEMORY (could not allocate memory)";
    case METIS_ERROR:
      return "METIS_ERROR (some other error)";
    default:
      return "an unknown return code";
  }
}

/// The graph in METIS's types.
struct MetisGraph {
  std::vector<idx_t> xadj, adjncy, vwgt, vsize, adjwgt;
  double vertex_scale = 1, edge_scale = 1;
  idx_t ncon = 1;  ///< weights per vertex (vwgt interleaved)
};

MetisGraph to_metis(const CellGraph& g) {
  MetisGraph m;
  m.xadj.assign(g.offsets.begin(), g.offsets.end());
  m.adjncy.assign(g.adjacency.begin(), g.adjacency.end());
  m.vwgt = quantise(g.vertex_weight, m.vertex_scale, 1e-3);
  if (!g.second_weight.empty()) {
    // Interleaved per vertex, as METIS reads ncon weights.
    double second_scale = 1;
    const auto second = quantise(g.second_weight, second_scale, 1e-3);
    std::vector<idx_t> both(2 * g.cells());
    for (std::size_t c = 0; c < g.cells(); ++c) both[2 * c] = m.vwgt[c], both[2 * c + 1] = second[c];
    m.vwgt = std::move(both);
    m.ncon = 2;
  }
  // The same scale rounds both copies of an edge alike: the quantised graph stays symmetric.
  m.adjwgt = quantise(g.edge_weight, m.edge_scale);
  std::vector<double> particles(g.cells());
  for (std::size_t c = 0; c < g.cells(); ++c) particles[c] = double(g.particles(c));
  double unused = 1;
  m.vsize = quantise(particles, unused);
  return m;
}

/// Edge cut of `owner` in the weights `w` (per adjacency entry), each undirected edge once.
template <class W>
double cut_of(const CellGraph& g, std::span<const std::int32_t> owner, const W& w) {
  double cut = 0;
  for (std::size_t c = 0; c < g.cells(); ++c)
    for (auto e = g.offsets[c]; e < g.offsets[c + 1]; ++e) {
      const auto n = static_cast<std::size_t>(g.adjacency[e]);
      if (n > c && owner[n] != owner[c]) cut += double(w[e]);
    }
  return cut;
}

/// METIS's total communication volume: each cell's vsize once per foreign rank among its neighbours.
std::int64_t volume_of(const CellGraph& g, std::span<const std::int32_t> owner,
                       std::span<const idx_t> vsize) {
  std::int64_t volume = 0;
  std::vector<std::int32_t> ranks;
  for (std::size_t c = 0; c < g.cells(); ++c) {
    ranks.clear();
    for (auto e = g.offsets[c]; e < g.offsets[c + 1]; ++e)
      if (owner[g.adjacency[e]] != owner[c]) ranks.push_back(owner[g.adjacency[e]]);
    std::sort(ranks.begin(), ranks.end());
    volume += std::int64_t(vsize[c]) * (std::unique(ranks.begin(), ranks.end()) - ranks.begin());
  }
  return volume;
}

double max_over_mean(std::span<const double> v) {
  if (v.empty()) return 1;
  const double mean = std::accumulate(v.begin(), v.end(), 0.0) / double(v.size());
  return mean > 0 ? *std::max_element(v.begin(), v.end()) / mean : 1;
}

/// Gives every rank without particles one non-empty cell: the lightest of the heaviest rank
/// (in particles) that has two or more. Returns the number of cells moved.
int repair_empty_ranks(const CellGraph& g, std::vector<std::int32_t>& owner, int nparts) {
  int moved = 0;
  for (;;) {
    std::vector<std::int64_t> particles(nparts, 0), filled(nparts, 0);
    for (std::size_t c = 0; c < g.cells(); ++c) {
      particles[owner[c]] += g.particles(c);
      filled[owner[c]] += g.particles(c) > 0;
    }
    const auto empty = std::find(particles.begin(), particles.end(), 0);
    if (empty == particles.end()) return moved;
    int donor = -1;
    for (int r = 0; r < nparts; ++r)
      if (filled[r] >= 2 && (donor < 0 || particles[r] > particles[donor])) donor = r;
    if (donor < 0) throw PartitionError("no rank has two cells with particles to give to an empty one");
    std::size_t give = g.cells();
    for (std::size_t c = 0; c < g.cells(); ++c)
      if (owner[c] == donor && g.particles(c) > 0 &&
          (give == g.cells() || g.vertex_weight[c] < g.vertex_weight[give]))
        give = c;
    owner[give] = static_cast<std::int32_t>(empty - particles.begin());
    ++moved;
  }
}

struct Candidate {
  std::vector<std::int32_t> owner;
  PartitionReport report;
};

/// One METIS call: the owners it returned (checked, then repaired where it left a rank empty).
MetisResult run_metis(const CellGraph& g, MetisGraph& m, const PartitionOptions& o, bool kway) {
  const char* fn = kway ? "METIS_PartGraphKway" : "METIS_PartGraphRecursive";
  const bool volume = o.objective == PartitionOptions::Objective::volume;
  idx_t nvtxs = static_cast<idx_t>(g.cells());
  idx_t ncon = m.ncon;
  idx_t nparts = o.nparts;
  idx_t objval = 0;
  std::vector<idx_t> part(g.cells(), 0);
  idx_t options[METIS_NOPTIONS];
  METIS_SetDefaultOptions(options);
  options[METIS_OPTION_OBJTYPE] = volume ? METIS_OBJTYPE_VOL : METIS_OBJTYPE_CUT;
  options[METIS_OPTION_NUMBERING] = 0;
  options[METIS_OPTION_SEED] = o.seed;
  options[METIS_OPTION_UFACTOR] = o.ufactor;
  if (kway && o.contiguous) options[METIS_OPTION_CONTIG] = 1;
  idx_t* vsize = volume ? m.vsize.data() : nullptr;
  const int code =
      kway ? METIS_PartGraphKway(&nvtxs, &ncon, m.xadj.data(), m.adjncy.data(), m.vwgt.data(), vsize,
                                 m.adjwgt.data(), &nparts, nullptr, nullptr, options, &objval, part.data())
           : METIS_PartGraphRecursive(&nvtxs, &ncon, m.xadj.data(), m.adjncy.data(), m.vwgt.data(), vsize,
                                      m.adjwgt.data(), &nparts, nullptr, nullptr, options, &objval,
                                      part.data());
  if (code != METIS_OK) {
    std::ostringstream os;
    os << fn << " returned " << metis_code_text(code) << " partitioning "
       << counts_text(g.cells(), g.non_empty_cells()) << " into " << o.nparts << " parts";
    throw PartitionError(os.str());
  }
  Candidate c;
  c.owner.resize(g.cells());
  for (std::size_t i = 0; i < g.cells(); ++i) {
    if (part[i] < 0 || part[i] >= nparts)
      throw PartitionError(std::string(fn) + " gave top cell " + std::to_string(i) + " the owner " +
                           std::to_string(part[i]) + ", outside [0, " + std::to_string(o.nparts) + ")");
    c.owner[i] = static_cast<std::int32_t>(part[i]);
  }
  // What METIS reported, recomputed from the owners it returned.
  const std::int64_t recomputed = volume
                                      ? volume_of(g, c.owner, m.vsize)
                                      : static_cast<std::int64_t>(std::llround(cut_of(g, c.owner, m.adjwgt)));
  if (recomputed != objval)
    throw PartitionError(
        std::string(fn) + " reported " + (volume ? "a communication volume" : "an edge cut") + " of " +
        std::to_string(objval) + ", the owners it returned give " + std::to_string(recomputed));
  const int moved = repair_empty_ranks(g, c.owner, o.nparts);
  return MetisResult{std::move(c.owner), static_cast<std::int64_t>(objval), moved};
}

/// The report of one METIS call's owners (a function of the graph, the options and the result
/// alone: any rank that holds them computes the same).
Candidate candidate_of(const CellGraph& g, const MetisGraph& m, const PartitionOptions& o, bool kway,
                       MetisResult result) {
  if (result.owner.size() != g.cells())
    throw PartitionError("a METIS result holds " + std::to_string(result.owner.size()) + " owners for " +
                         std::to_string(g.cells()) + " top cells");
  const bool volume = o.objective == PartitionOptions::Objective::volume;
  Candidate c;
  c.owner = std::move(result.owner);
  c.report = evaluate(g, c.owner, o.nparts);
  c.report.method = kway ? "kway" : "recursive";
  c.report.objective = volume ? "volume" : "cut";
  c.report.metis_objval = result.objval;
  c.report.moved_cells = result.moved_cells;
  c.report.vertex_weight_scale = m.vertex_scale;
  c.report.edge_weight_scale = m.edge_scale;
  c.report.edge_cut = static_cast<std::int64_t>(std::llround(cut_of(g, c.owner, m.adjwgt)));
  c.report.comm_volume = volume_of(g, c.owner, m.vsize);
  // The balance METIS was held to, in its quantised weights (each constraint; the worst).
  c.report.metis_imbalance = 0;
  double granularity = 0;
  for (idx_t k = 0; k < m.ncon; ++k) {
    std::vector<double> qpart(o.nparts, 0);
    double qmax = 0, qsum = 0;
    for (std::size_t i = 0; i < g.cells(); ++i) {
      const double w = double(m.vwgt[i * std::size_t(m.ncon) + std::size_t(k)]);
      qpart[c.owner[i]] += w;
      qmax = std::max(qmax, w);
      qsum += w;
    }
    c.report.metis_imbalance = std::max(c.report.metis_imbalance, max_over_mean(qpart));
    granularity = std::max(granularity, qmax / (qsum / o.nparts));
  }
  c.report.imbalance_tolerance = 1 + o.ufactor / 1000.0 + granularity;
  c.report.balance_target = 1.01 * (1 + o.ufactor / 1000.0) * std::max(1.0, granularity);
  c.report.seed = o.seed;
  return c;
}

/// Numbers the parts of `owner` after the ranks holding most of their particles now (greedily,
/// the largest overlap first; METIS numbers its parts arbitrarily) and returns the particles
/// whose cell's part is then their holder's.
std::int64_t number_after_holders(std::vector<std::int32_t>& owner, const PartitionOptions& o) {
  const auto n = std::size_t(o.nparts);
  std::vector<std::int64_t> overlap(n * n, 0);  // [holder][part]
  for (std::size_t c = 0; c < owner.size(); ++c)
    if (o.held[c] > 0) overlap[std::size_t(o.holder[c]) * n + std::size_t(owner[c])] += o.held[c];
  std::int64_t kept = 0;
  const auto rank_of_part = ranks_of_parts(overlap, n, &kept);
  for (auto& p : owner) p = rank_of_part[std::size_t(p)];
  return kept;
}

}  // namespace

std::size_t CellGraph::non_empty_cells() const {
  std::size_t n = 0;
  for (std::size_t c = 0; c < cells(); ++c) n += particles(c) > 0;
  return n;
}

double CellGraph::total_edge_weight() const {
  double sum = 0;
  for (std::size_t c = 0; c < cells(); ++c)
    for (auto e = offsets[c]; e < offsets[c + 1]; ++e)
      if (static_cast<std::size_t>(adjacency[e]) > c) sum += edge_weight[e];
  return sum;
}

EdgeWeighting edge_weighting_from(const std::string& name) {
  if (name == "tasks") return EdgeWeighting::pair_tasks;
  if (name == "work") return EdgeWeighting::pair_work;
  if (name == "product") return EdgeWeighting::count_product;
  if (name == "sum") return EdgeWeighting::count_sum;
  throw std::invalid_argument("edge weighting '" + name + "' is not one of tasks, work, product, sum");
}

const char* name_of(EdgeWeighting w) {
  switch (w) {
    case EdgeWeighting::pair_tasks:
      return "tasks";
    case EdgeWeighting::pair_work:
      return "work";
    case EdgeWeighting::count_product:
      return "product";
    case EdgeWeighting::count_sum:
      return "sum";
  }
  return "?";
}

PartitionMethod partition_method_from(const std::string& name) {
  if (name == "auto") return PartitionMethod::automatic;
  if (name == "kway") return PartitionMethod::kway;
  if (name == "recursive") return PartitionMethod::recursive;
  throw std::invalid_argument("partition method '" + name + "' is not one of auto, kway, recursive");
}

const char* name_of(PartitionMethod m) {
  switch (m) {
    case PartitionMethod::automatic:
      return "auto";
    case PartitionMethod::kway:
      return "kway";
    case PartitionMethod::recursive:
      return "recursive";
  }
  return "?";
}

CellGraph grid_graph(std::array<int, 3> dims, int dimension, bool periodic, std::span<const std::int64_t> gas,
                     std::span<const std::int64_t> collisionless) {
  for (int d = 0; d < 3; ++d)
    if (dims[d] < 1 || (d >= dimension && dims[d] != 1))
      throw std::invalid_argument("grid_graph: bad grid dimensions");
  const std::size_t n = std::size_t(dims[0]) * dims[1] * dims[2];
  if (gas.size() != n || (!collisionless.empty() && collisionless.size() != n))
    throw std::invalid_argument("grid_graph: " + std::to_string(n) + " cells, counts for " +
                                std::to_string(gas.size()));
  CellGraph g;
  g.dims = dims;
  g.dimension = dimension;
  g.periodic = periodic;
  g.gas.assign(gas.begin(), gas.end());
  g.collisionless.assign(n, 0);
  if (!collisionless.empty()) g.collisionless.assign(collisionless.begin(), collisionless.end());
  g.offsets.assign(1, 0);
  const int r[3] = {1, dimension > 1 ? 1 : 0, dimension > 2 ? 1 : 0};
  std::vector<std::int32_t> row;
  for (int k = 0; k < dims[2]; ++k)
    for (int j = 0; j < dims[1]; ++j)
      for (int i = 0; i < dims[0]; ++i) {
        const std::size_t c = std::size_t(i) + dims[0] * (std::size_t(j) + dims[1] * std::size_t(k));
        row.clear();
        for (int dk = -r[2]; dk <= r[2]; ++dk)
          for (int dj = -r[1]; dj <= r[1]; ++dj)
            for (int di = -r[0]; di <= r[0]; ++di) {
              int m[3] = {i + di, j + dj, k + dk};
              bool outside = false;
              for (int d = 0; d < 3; ++d) {
                if (m[d] >= 0 && m[d] < dims[d]) continue;
                if (!periodic) outside = true;
                m[d] = (m[d] + dims[d]) % dims[d];
              }
              if (outside) continue;
              const auto nb = static_cast<std::int32_t>(m[0] + dims[0] * (m[1] + dims[1] * m[2]));
              if (static_cast<std::size_t>(nb) != c) row.push_back(nb);  // small periodic grids wrap onto c
            }
        std::sort(row.begin(), row.end());
        row.erase(std::unique(row.begin(), row.end()), row.end());
        g.adjacency.insert(g.adjacency.end(), row.begin(), row.end());
        g.offsets.push_back(static_cast<std::int64_t>(g.adjacency.size()));
      }
  g.vertex_weight.resize(n);
  for (std::size_t c = 0; c < n; ++c) g.vertex_weight[c] = double(g.particles(c));
  g.edge_weight.resize(g.adjacency.size());
  for (std::size_t c = 0; c < n; ++c)
    for (auto e = g.offsets[c]; e < g.offsets[c + 1]; ++e)
      g.edge_weight[e] = double(g.particles(c)) * double(g.particles(g.adjacency[e]));
  return g;
}

CellGraph graph_of(const space::Space& space, EdgeWeighting edges, double search_factor) {
  const auto& cells = space.cells();
  const auto& top = space.top_cells();
  std::vector<std::int64_t> gas(top.size()), dm(top.size());
  for (std::size_t t = 0; t < top.size(); ++t) {
    gas[t] = static_cast<std::int64_t>(cells[top[t]].count[0]);
    dm[t] = static_cast<std::int64_t>(cells[top[t]].count[1]);
  }
  CellGraph g = grid_graph(space.top_dims(), space.settings().dimension, space.settings().periodic, gas, dm);
  const bool any_gas = std::any_of(gas.begin(), gas.end(), [](std::int64_t n) { return n > 0; });
  const bool tree = edges == EdgeWeighting::pair_tasks || edges == EdgeWeighting::pair_work;
  if (edges == EdgeWeighting::count_product) return g;
  if (!tree || search_factor <= 0 || !any_gas) {
    for (std::size_t c = 0; c < g.cells(); ++c)
      for (auto e = g.offsets[c]; e < g.offsets[c + 1]; ++e)
        g.edge_weight[e] = double(g.particles(c) + g.particles(g.adjacency[e]));
    return g;
  }

  // Top cell of every cell: parents come before their children.
  std::vector<std::int32_t> top_of(cells.size(), -1);
  for (std::size_t t = 0; t < top.size(); ++t) top_of[top[t]] = static_cast<std::int32_t>(t);
  for (std::size_t c = 0; c < cells.size(); ++c)
    if (top_of[c] < 0) top_of[c] = top_of[cells[c].parent];
  std::fill(g.edge_weight.begin(), g.edge_weight.end(), 0.0);
  const auto add = [&](std::int32_t a, std::int32_t b, double w) {
    const auto first = g.adjacency.begin() + g.offsets[a], last = g.adjacency.begin() + g.offsets[a + 1];
    const auto it = std::lower_bound(first, last, b);
    if (it == last || *it != b)
      throw PartitionError("leaf pair between top cells that are not stencil neighbours");
    g.edge_weight[static_cast<std::size_t>(it - g.adjacency.begin())] += w;
  };
  const auto pairs = space.leaf_pairs([&](const space::Cell& c) { return search_factor * c.h_max; }, true);
  for (const auto& p : pairs) {
    const std::int32_t a = top_of[p.ci], b = top_of[p.cj];
    const auto na = cells[p.ci].count[0], nb = cells[p.cj].count[0];
    if (a == b || na == 0 || nb == 0) continue;  // the SPH loops pair gas leaves only
    const double w = edges == EdgeWeighting::pair_tasks ? 1.0 : double(na) * double(nb);
    add(a, b, w);
    add(b, a, w);
  }
  return g;
}

Partition partition(const CellGraph& g, const PartitionOptions& o, const MetisRunner& runner) {
  const std::size_t non_empty = g.non_empty_cells();
  if (o.nparts < 1) throw InputError("cannot partition over " + std::to_string(o.nparts) + " ranks");
  if (std::size_t(o.nparts) > non_empty)
    throw InputError("cannot partition " + counts_text(g.cells(), non_empty) + " over " +
                     std::to_string(o.nparts) +
                     " ranks: every rank needs a cell with particles (use fewer ranks, or more top cells)");
  if (g.vertex_weight.size() != g.cells() || g.edge_weight.size() != g.adjacency.size() ||
      g.offsets.size() != g.cells() + 1 || (!g.second_weight.empty() && g.second_weight.size() != g.cells()))
    throw std::invalid_argument("partition: graph arrays of inconsistent sizes");

  if (o.nparts == 1) {
    Partition p;
    p.owner.assign(g.cells(), 0);
    p.report = evaluate(g, p.owner, 1);
    p.report.method = "single";
    p.report.objective = o.objective == PartitionOptions::Objective::volume ? "volume" : "cut";
    p.report.imbalance_tolerance = 1;
    return p;
  }
  MetisGraph m = to_metis(g);
  const bool cut = o.objective == PartitionOptions::Objective::cut;
  const bool holders = !o.holder.empty() || !o.held.empty();
  if (holders) {
    if (o.holder.size() != g.cells() || o.held.size() != g.cells())
      throw std::invalid_argument("partition: holders given for " + std::to_string(o.holder.size()) + " and " +
                                  std::to_string(o.held.size()) + " of " + std::to_string(g.cells()) + " cells");
    for (std::size_t c = 0; c < g.cells(); ++c)
      if (o.holder[c] < 0 || o.holder[c] >= o.nparts || o.held[c] < 0)
        throw std::invalid_argument("partition: cell " + std::to_string(c) + " held by " + std::to_string(o.holder[c]) +
                                    " (" + std::to_string(o.held[c]) + " particles), not a rank of " +
                                    std::to_string(o.nparts));
  }
  // The same graph with the edges along the present borders cheaper to cut.
  MetisGraph along = m;
  if (holders)
    for (std::size_t c = 0; c < g.cells(); ++c)
      for (auto e = g.offsets[c]; e < g.offsets[c + 1]; ++e)
        if (o.holder[c] != o.holder[std::size_t(g.adjacency[std::size_t(e)])])
          along.adjwgt[std::size_t(e)] =
              std::max<idx_t>(1, idx_t(std::llround(double(m.adjwgt[std::size_t(e)]) / kBorderDiscount)));
  if (o.method == PartitionMethod::recursive && !cut)
    throw std::invalid_argument("METIS_PartGraphRecursive minimises the edge cut only, not the volume");
  std::vector<Candidate> tried;
  // METIS calls, made by `runner` (one after the other here by default).
  struct Call {
    bool kway = true;
    int seed = 1;
    bool along_borders = false;
  };
  auto run_calls = [&](const std::vector<Call>& calls) {
    const auto call = [&](std::size_t i) {
      PartitionOptions oi = o;
      oi.seed = calls.at(i).seed;
      return run_metis(g, calls.at(i).along_borders ? along : m, oi, calls.at(i).kway);
    };
    std::vector<MetisResult> results;
    if (runner) {
      results = runner(calls.size(), call);
    } else {
      for (std::size_t i = 0; i < calls.size(); ++i) results.push_back(call(i));
    }
    if (results.size() != calls.size())
      throw PartitionError("the METIS runner returned " + std::to_string(results.size()) + " results for " +
                           std::to_string(calls.size()) + " calls");
    for (std::size_t i = 0; i < calls.size(); ++i) {
      PartitionOptions oi = o;
      oi.seed = calls[i].seed;
      // Judged in the true weights whichever graph METIS saw.
      tried.push_back(candidate_of(g, m, oi, calls[i].kway, std::move(results[i])));
      if (holders) {
        tried.back().report.kept_particles = number_after_holders(tried.back().owner, o);
        tried.back().report.along_borders = calls[i].along_borders;
      }
    }
  };
  std::vector<Call> first;
  const bool recursive = o.method == PartitionMethod::recursive ||
                         (o.method == PartitionMethod::automatic && o.nparts <= 8 && cut);
  for (bool along_borders : {false, true}) {
    if (along_borders && !holders) break;
    if (o.method != PartitionMethod::recursive) first.push_back({true, o.seed, along_borders});
    // Recursive bisection is tried for few ranks because it often cuts less there (clustered
    // 24^3 box, 4 ranks: 1.3e6 against k-way's 5.5e6, tests/domain).
    if (recursive) first.push_back({false, o.seed, along_borders});
  }
  run_calls(first);
  const auto balanced = [](const Candidate& c) {
    return c.report.metis_imbalance <= c.report.balance_target;
  };
  // When a few cells weigh nearly a rank's share, k-way METIS may leave a rank at ~2x the mean
  // (Evrard 1e7, 32^3 top cells, 1024 ranks: 1.52 with seed 1, 1.14 with another tolerance): other
  // seeds, fixed, so the result stays deterministic.
  if (o.method == PartitionMethod::automatic && std::none_of(tried.begin(), tried.end(), balanced))
    for (int extra = 1; extra <= 3; ++extra) {
      run_calls({{true, o.seed + extra, false}});
      if (balanced(tried.back())) break;
    }
  // The smaller cut among the balanced ones; if none is, the better balanced.
  const Candidate* best = &tried.front();
  for (const Candidate& c : tried) {
    if (&c == best) continue;
    const bool c_ok = balanced(c), b_ok = balanced(*best);
    if ((c_ok && !b_ok) || (c_ok == b_ok && (c_ok ? c.report.edge_cut < best->report.edge_cut
                                                  : c.report.metis_imbalance < best->report.metis_imbalance)))
      best = &c;
  }
  // Where the particles are now: among the balanced results cutting at most kKeepCutTolerance
  // more than that, the one moving the fewest particles (then the smaller cut).
  if (holders && balanced(*best)) {
    const double cut_limit = double(best->report.edge_cut) * (1 + kKeepCutTolerance);
    const Candidate* keep = best;
    for (const Candidate& c : tried)
      if (balanced(c) && double(c.report.edge_cut) <= cut_limit &&
          (c.report.kept_particles > keep->report.kept_particles ||
           (c.report.kept_particles == keep->report.kept_particles && c.report.edge_cut < keep->report.edge_cut)))
        keep = &c;
    best = keep;
  }
  Partition out{best->owner, best->report};
  out.report.metis_calls = static_cast<int>(tried.size());
  return out;
}

PartitionReport evaluate(const CellGraph& g, std::span<const std::int32_t> owner, int nparts) {
  if (owner.size() != g.cells()) throw std::invalid_argument("evaluate: one owner per cell needed");
  PartitionReport r;
  r.nparts = nparts;
  r.method = "given";
  r.part_weight.assign(nparts, 0);
  r.part_particles.assign(nparts, 0);
  r.part_cells.assign(nparts, 0);
  std::vector<double> second(g.second_weight.empty() ? 0 : std::size_t(nparts), 0.0);
  for (std::size_t c = 0; c < g.cells(); ++c) {
    const int p = owner[c];
    if (p < 0 || p >= nparts)
      throw PartitionError("top cell " + std::to_string(c) + " has owner " + std::to_string(p) +
                           ", outside [0, " + std::to_string(nparts) + ")");
    r.part_weight[p] += g.vertex_weight[c];
    if (!second.empty()) second[p] += g.second_weight[c];
    r.part_particles[p] += g.particles(c);
    ++r.part_cells[p];
  }
  r.cut_weight = cut_of(g, owner, g.edge_weight);
  const double total = g.total_edge_weight();
  r.cut_fraction = total > 0 ? r.cut_weight / total : 0;
  r.imbalance = max_over_mean(r.part_weight);
  r.second_imbalance = max_over_mean(second);
  r.metis_imbalance = std::max(r.imbalance, r.second_imbalance);
  std::vector<double> np(r.part_particles.begin(), r.part_particles.end());
  r.particle_imbalance = max_over_mean(np);
  return r;
}

std::vector<std::int32_t> ranks_of_parts(std::span<const std::int64_t> overlap, std::size_t n, std::int64_t* kept) {
  if (overlap.size() != n * n) throw std::invalid_argument("ranks_of_parts: the overlap is not ranks x parts");
  std::vector<std::int32_t> rank_of_part(n, -1);
  std::vector<std::uint8_t> taken(n, 0);
  std::int64_t staying = 0;
  for (std::size_t k = 0; k < n; ++k) {
    std::int64_t best = -1;
    std::size_t best_r = 0, best_p = 0;
    for (std::size_t r = 0; r < n; ++r)
      for (std::size_t p = 0; p < n; ++p)
        if (!taken[r] && rank_of_part[p] < 0 && overlap[r * n + p] > best) best = overlap[r * n + p], best_r = r, best_p = p;
    rank_of_part[best_p] = std::int32_t(best_r);
    taken[best_r] = 1;
    staying += best;
  }
  if (kept) *kept = staying;
  return rank_of_part;
}

std::vector<std::int32_t> slab_owners(const CellGraph& g, int nparts) {
  // Cells in x-major order (i slowest), cut into nparts runs of equal cumulative weight.
  const auto [nx, ny, nz] = g.dims;
  std::vector<std::int32_t> owner(g.cells(), 0);
  double total = std::accumulate(g.vertex_weight.begin(), g.vertex_weight.end(), 0.0);
  double seen = 0;
  for (int i = 0; i < nx; ++i)
    for (int j = 0; j < ny; ++j)
      for (int k = 0; k < nz; ++k) {
        const std::size_t c = std::size_t(i) + nx * (std::size_t(j) + ny * std::size_t(k));
        // The rank whose share holds the middle of this cell's weight.
        const double mid = seen + 0.5 * g.vertex_weight[c];
        owner[c] = std::min(nparts - 1, static_cast<int>(total > 0 ? mid / total * nparts : 0));
        seen += g.vertex_weight[c];
      }
  return owner;
}

RepartitionDecision decide_repartition(std::span<const double> costs, double threshold,
                                       double updated_fraction, double min_updated_fraction) {
  RepartitionDecision d;
  if (costs.empty()) return d;
  const auto [lo, hi] = std::minmax_element(costs.begin(), costs.end());
  const double mean = std::accumulate(costs.begin(), costs.end(), 0.0) / double(costs.size());
  if (!(mean > 0)) return d;
  d.balance = (*hi - *lo) / mean;
  d.max_over_mean = *hi / mean;
  d.repartition = updated_fraction >= min_updated_fraction && d.balance > threshold;
  return d;
}

double multipole_bytes(int order) {
  if (order < 1 || order > gravity::kMaxMultipoleOrder)
    throw std::invalid_argument("multipole order " + std::to_string(order) + " outside 1.." +
                                std::to_string(gravity::kMaxMultipoleOrder));
  const int doubles = 1 + 3 + 1 + gravity::moment_count(order + 1) + (order + 3) + (order + 2);
  return 8.0 * doubles;
}

ExchangeEstimate exchange_estimate(const CellGraph& g, std::span<const std::int32_t> owner, int nparts,
                                   const ExchangeModel& model) {
  if (owner.size() != g.cells()) throw std::invalid_argument("exchange_estimate: one owner per cell needed");
  ExchangeEstimate x;
  x.hydro_bytes.assign(nparts, 0);
  x.gravity_bytes.assign(nparts, 0);
  x.multipole_bytes.assign(nparts, 0);
  x.total_bytes.assign(nparts, 0);
  x.foreign_cells.assign(nparts, 0);
  std::vector<std::int64_t> owned(nparts, 0);
  for (std::size_t c = 0; c < g.cells(); ++c) ++owned[owner[c]];
  // Each foreign cell once per receiving rank: the last rank that counted it, per cell.
  std::vector<std::int32_t> counted_for(g.cells(), -1);
  std::vector<std::vector<std::int32_t>> cells_of(nparts);
  for (std::size_t c = 0; c < g.cells(); ++c) cells_of[owner[c]].push_back(static_cast<std::int32_t>(c));
  for (int r = 0; r < nparts; ++r) {
    for (std::int32_t c : cells_of[r])
      for (auto e = g.offsets[c]; e < g.offsets[c + 1]; ++e) {
        const std::int32_t n = g.adjacency[e];
        if (owner[n] == r || counted_for[n] == r) continue;
        counted_for[n] = r;
        ++x.foreign_cells[r];
        x.hydro_bytes[r] += model.gas_bytes * double(g.gas[n]);
        x.gravity_bytes[r] += model.gravity_bytes * double(g.particles(n));
      }
    x.multipole_bytes[r] = model.multipole_bytes * double(std::int64_t(g.cells()) - owned[r]);
    x.total_bytes[r] = x.hydro_bytes[r] + x.gravity_bytes[r] + x.multipole_bytes[r];
  }
  x.max_bytes = *std::max_element(x.total_bytes.begin(), x.total_bytes.end());
  x.mean_bytes = std::accumulate(x.total_bytes.begin(), x.total_bytes.end(), 0.0) / nparts;
  return x;
}

}  // namespace banyan::domain
