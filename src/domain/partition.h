// Domain decomposition over MPI ranks (SWIFT's way): every rank holds the same top-level grid of
// the space and each top-level cell has one owner. The owners come from a METIS partition of the
// top cells' graph: one vertex per top cell weighted by its cost (measured task time, or its
// particle count before anything was measured) and optionally by a second quantity to balance
// (the engine's: the particles' expected work by time bin), one edge per pair of cells of the pair stencil
// weighted by the pair interactions between them. Also here: when to repartition (SWIFT's
// trigger) and what a partition costs in messages (bytes each rank receives per step).
//
// No METIS type appears in this header: weights are doubles, quantised to METIS's 32-bit idx_t
// inside partition.cpp.
#pragma once

#include <array>
#include <cstdint>
#include <functional>
#include <span>
#include <stdexcept>
#include <string>
#include <vector>

namespace banyan::space {
class Space;
}

namespace banyan::domain {

/// A METIS call that failed (its return code named in the message), or a result that breaks an
/// invariant (every cell one owner, METIS's edge cut equal to the recomputed one). Exit code 1.
class PartitionError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// The top-level cells as a graph in CSR form: the neighbours of cell c are
/// adjacency[offsets[c] .. offsets[c+1]), sorted, each with edge_weight at the same index (the
/// graph is symmetric: w(a, b) = w(b, a)). Cells are numbered as Space::top_cells(), i.e.
/// i + nx (j + ny k).
struct CellGraph {
  std::array<int, 3> dims{1, 1, 1};
  int dimension = 3;
  bool periodic = false;
  std::vector<std::int64_t> offsets;  ///< size cells() + 1
  std::vector<std::int32_t> adjacency;
  std::vector<double> edge_weight;          ///< per adjacency entry
  std::vector<double> vertex_weight;        ///< per cell: cost (default: particle count)
  /// Per cell, optional: a second quantity each part must hold its share of (METIS's
  /// multi-constraint partitioning, Karypis & Kumar 1998, SC'98), e.g. the particles of the
  /// deepest time bins beside the cost of a full step. Empty: one constraint.
  std::vector<double> second_weight;
  std::vector<std::int64_t> gas;            ///< particles per cell, PartType0
  std::vector<std::int64_t> collisionless;  ///< particles per cell, PartType1

  std::size_t cells() const { return gas.size(); }
  std::int64_t particles(std::size_t c) const { return gas[c] + collisionless[c]; }
  /// Number of cells holding at least one particle.
  std::size_t non_empty_cells() const;
  /// Sum of the edge weights, each undirected edge once.
  double total_edge_weight() const;
};

/// How the edges are weighted.
enum class EdgeWeighting {
  pair_tasks,     ///< leaf-pair tasks between the two top cells (SPH search radius of the space)
  pair_work,      ///< sum of n_a n_b over those leaf pairs: the pair tasks' particle interactions
  count_product,  ///< n_i n_j of the two top cells (needs no tree)
  count_sum,      ///< n_i + n_j: the particles a cut edge sends (needs no tree)
};
/// "tasks", "work", "product", "sum" -> EdgeWeighting; throws std::invalid_argument naming them.
EdgeWeighting edge_weighting_from(const std::string& name);
const char* name_of(EdgeWeighting w);

/// The pair stencil of a grid: the 3^d - 1 neighbours of each cell (wrapped when periodic, as
/// Space::leaf_pairs pairs top cells), with the given particle counts per cell. Vertex weights
/// are the particle counts; edge weights n_i n_j (count_product).
CellGraph grid_graph(std::array<int, 3> dims, int dimension, bool periodic, std::span<const std::int64_t> gas,
                     std::span<const std::int64_t> collisionless = {});

/// The top-level cells of a built space (Space::rebuild done, bounds set). pair_tasks and
/// pair_work list the leaf pairs as the SPH density loop does: boxes within
/// search_factor * h_max of each other (search_factor: Sph::neighbour_search_factor(); with 0,
/// or a space without gas, those weightings fall back to count_sum).
///
/// Which to use: weights that grow as n^2 (pair_work, count_product) make METIS's heavy-edge
/// coarsening glue dense cells together, and past ~100 ranks it cannot balance them again
/// (clustered 1e7 box, 32^3 top cells, 1024 ranks: imbalance 44 with pair_work, 9.7 with
/// pair_tasks, where 9.7 is the heaviest cell over the mean rank); pair_tasks is the default.
CellGraph graph_of(const space::Space& space, EdgeWeighting edges, double search_factor);

/// How METIS is called.
enum class PartitionMethod {
  automatic,  ///< k-way; for nparts <= 8 recursive bisection too, the smaller cut kept (see partition())
  kway,       ///< METIS_PartGraphKway
  recursive,  ///< METIS_PartGraphRecursive
};
PartitionMethod partition_method_from(const std::string& name);  ///< "auto", "kway", "recursive"
const char* name_of(PartitionMethod m);

struct PartitionOptions {
  int nparts = 1;
  PartitionMethod method = PartitionMethod::automatic;
  /// METIS_OPTION_UFACTOR: allowed imbalance of the (quantised) vertex weights, (1 + u/1000).
  /// 30 is METIS's own default for k-way.
  int ufactor = 30;
  /// METIS_OPTION_SEED: fixed, so that the same graph always gives the same owners.
  int seed = 1;
  /// METIS_OPTION_CONTIG (k-way only): ask for contiguous parts.
  bool contiguous = false;
  /// METIS_OPTION_OBJTYPE: the edge cut, or (k-way only; automatic then skips recursive
  /// bisection) the total communication volume: every cell counted, with its particle count as
  /// vsize, once for each foreign rank owning a stencil neighbour (what exchange_estimate sums).
  enum class Objective { cut, volume } objective = Objective::cut;
  /// Where the particles are now, per cell of the graph (both empty: a first partition): the
  /// rank holding most of the cell's particles, and how many it holds. With them, partition()
  /// also calls METIS on the graph with the edges along the present borders cheaper to cut
  /// (kBorderDiscount), numbers every result's parts after the ranks holding most of their
  /// particles, and keeps, among the balanced results whose cut is within kKeepCutTolerance of
  /// the smallest, the one that leaves the most particles where they are.
  std::span<const std::int32_t> holder;
  std::span<const std::int64_t> held;
};

/// Edges between cells held by different ranks are cut at 1/kBorderDiscount of their weight in
/// the extra METIS calls of a repartition (PartitionOptions::holder): METIS then prefers the
/// present borders where they cut about as little as elsewhere (Schloegel, Karypis & Kumar
/// 2000 weigh migration against the cut the same way), and the true cut judges the result.
inline constexpr double kBorderDiscount = 4;
/// A result cutting up to this fraction more than the smallest cut may be kept when it moves
/// fewer particles: a fresh partition of two ranks cut along another axis moves half of them.
inline constexpr double kKeepCutTolerance = 0.05;

/// What a partition achieved.
struct PartitionReport {
  int nparts = 1;
  std::string method;     ///< "single" (nparts 1: no METIS call), "kway" or "recursive"
  std::string objective;  ///< "cut" or "volume"
  /// What METIS reports (objval: the edge cut, or the communication volume with
  /// Objective::volume) for the owners it returned; partition() recomputes it from those owners
  /// and throws PartitionError when the two differ.
  std::int64_t metis_objval = 0;
  /// Recomputed from the final owners, in the quantised weights METIS saw: the edge cut, and
  /// the communication volume (sum over cells of vsize = max(1, particles) times the foreign
  /// ranks among its stencil neighbours). Equal to metis_objval unless moved_cells > 0 or
  /// along_borders (METIS's value is then in the discounted weights it saw).
  std::int64_t edge_cut = 0;
  std::int64_t comm_volume = 0;
  /// Cells moved after METIS to give a rank it left without particles one (0 for any input
  /// where each rank can get a share: METIS only fails to when a few cells outweigh the rest).
  int moved_cells = 0;
  double edge_weight_scale = 1;  ///< quantised = max(1, round(weight * scale))
  double vertex_weight_scale = 1;
  /// Cut in the input edge weights, and as a fraction of all edge weight.
  double cut_weight = 0;
  double cut_fraction = 0;
  /// max part weight / mean part weight, in the input vertex weights and in METIS's quantised
  /// ones (what ufactor bounds; with a second weight, the larger of the two constraints').
  double imbalance = 1;
  double metis_imbalance = 1;
  /// The same in CellGraph::second_weight (1 without it).
  double second_imbalance = 1;
  /// Tolerance the parts were held to: 1 + ufactor/1000 plus the granularity, largest quantised
  /// vertex weight over the mean part weight (one cell cannot be split).
  double imbalance_tolerance = 1;
  /// What counts as balanced when choosing among METIS results: (1 + ufactor/1000) times the
  /// larger of 1 and the largest quantised vertex weight over the mean part weight, plus 1 %.
  double balance_target = 1;
  int metis_calls = 0;  ///< METIS runs partition() compared (0 for nparts = 1)
  int seed = 0;         ///< METIS_OPTION_SEED of the run kept
  std::vector<double> part_weight;
  std::vector<std::int64_t> part_particles;
  std::vector<std::int64_t> part_cells;
  double particle_imbalance = 1;  ///< max part particles / mean
  /// With PartitionOptions::holder: the particles whose holder owns their cell (the parts
  /// numbered after their holders), and whether the result came from the calls favouring the
  /// present borders. -1 / false without.
  std::int64_t kept_particles = -1;
  bool along_borders = false;
};

struct Partition {
  std::vector<std::int32_t> owner;  ///< per top cell, in [0, nparts)
  PartitionReport report;
};

/// What one METIS call of partition() gave: the owners (after giving a rank it left empty a
/// cell), METIS's objective value, and how many cells were moved so.
struct MetisResult {
  std::vector<std::int32_t> owner;
  std::int64_t objval = 0;
  int moved_cells = 0;
};
using MetisRunner =
    std::function<std::vector<MetisResult>(std::size_t calls, const std::function<MetisResult(std::size_t)>& call)>;

/// Partitions the cells over `options.nparts` ranks: METIS_PartGraphKway, or for nparts <= 8
/// (automatic) both it and METIS_PartGraphRecursive, keeping the smaller edge cut among the
/// results balanced to PartitionReport::balance_target (the smaller imbalance if neither is);
/// automatic retries k-way with seeds seed+1..seed+3 while no result is balanced. With
/// PartitionOptions::holder, the same calls again on the graph favouring the present borders,
/// and the choice among them as that option says.
/// Zero vertex weights (empty cells) are raised to 1, as METIS needs positive weights, with the
/// other weights scaled up where needed so that the empty cells add at most 1e-3 of the total.
/// A rank METIS leaves without particles gets the lightest non-empty cell of the heaviest rank
/// that has two (PartitionReport::moved_cells).
/// nparts = 1 makes no METIS call: every cell on rank 0, cut 0. Throws InputError when nparts
/// < 1 or exceeds the cells holding particles (naming both counts), PartitionError with the
/// METIS return code when METIS fails. Deterministic: the same graph gives the same owners.
///
/// `runner` makes the METIS calls (default: one after the other here): given their number and
/// a function that makes call i (which throws PartitionError when METIS fails), it returns their
/// results in order. The results, and the choice among them, do not depend on where each call
/// ran, so a caller with several ranks can make the calls on different ranks at once
/// (Engine::partition_top_cells: k-way on one, recursive bisection on another).
Partition partition(const CellGraph& graph, const PartitionOptions& options, const MetisRunner& runner = {});

/// The report of any owner assignment (e.g. a slab split to compare METIS against, or a
/// partition from an earlier step under new weights). metis_objval, edge_cut and comm_volume
/// are left at 0 (they are in METIS's quantised weights); cut_weight is in the graph's.
PartitionReport evaluate(const CellGraph& graph, std::span<const std::int32_t> owner, int nparts);

/// Parts to ranks by how many particles each rank holds of each part (`overlap`, n × n, row
/// rank, column part): greedily, the largest overlap first (METIS numbers its parts
/// arbitrarily). Returns rank_of_part; `kept`, if given: the particles whose part goes to the
/// rank holding them.
std::vector<std::int32_t> ranks_of_parts(std::span<const std::int64_t> overlap, std::size_t n,
                                         std::int64_t* kept = nullptr);

/// Owners by slabs along x: cell columns i assigned in order so that every rank gets about the
/// same vertex weight (the naive decomposition METIS is measured against).
std::vector<std::int32_t> slab_owners(const CellGraph& graph, int nparts);

/// Whether to repartition, from each rank's measured cost of the last step (CPU seconds of its
/// tasks). SWIFT's DomainDecomposition:trigger (default 0.05, engine_repartition_trigger):
/// repartition when (max - min) / mean > threshold, and only after a step that updated at
/// least `min_updated_fraction` of the particles (SWIFT's minfrac, default 0.95 in its code;
/// costs of partial steps do not represent a full one). SWIFT's trigger > 1 (every N steps) is
/// the caller's counter, not this function's.
struct RepartitionDecision {
  bool repartition = false;
  double balance = 0;        ///< (max - min) / mean: what the threshold is compared with
  double max_over_mean = 1;  ///< max / mean (max/mean - 1 is the time lost to the slowest rank)
};
RepartitionDecision decide_repartition(std::span<const double> rank_costs, double threshold = 0.05,
                                       double updated_fraction = 1, double min_updated_fraction = 0.95);

/// Bytes a rank receives per step for the pair interactions with foreign cells, when every
/// particle is active. SWIFT's proxies: a rank receives the whole of every foreign top cell that
/// is in the pair stencil of one of its own (once, however many of its cells touch it).
struct ExchangeModel {
  /// Per gas particle per step: density loop 65 (Coordinates 24, velocities 24, Masses 8,
  /// SmoothingLength 8, time bin 1), force loop 56 (Density, Pressure, sound speed, grad-h term,
  /// Balsara switch, viscosity alpha, predicted internal energy: 8 each), limiter 9 (step end 8,
  /// time bin 1). 0 without hydro.
  double gas_bytes = 130;
  /// Per particle of either species per step, the near-field gravity (P2P) with the stencil
  /// cells: Coordinates 24, Masses 8. 0 without self-gravity.
  double gravity_bytes = 32;
  /// Per foreign top cell per step, the one collective (allgather) of the top-level multipoles
  /// every rank's tree walk reads: see multipole_bytes(). 0 without self-gravity.
  double multipole_bytes = 0;
};
/// Bytes of one top-level multipole of order p as the far field reads it: mass, centre of mass
/// (3), r_max, the traceless moments of ranks 0..p+1, and the p+3 radial moments B_n and p+2
/// tensor norms of the error bound (gravity/multipole.h), 8 bytes each.
double multipole_bytes(int order);

struct ExchangeEstimate {
  std::vector<double> hydro_bytes;          ///< per rank
  std::vector<double> gravity_bytes;        ///< per rank: particles of foreign stencil cells
  std::vector<double> multipole_bytes;      ///< per rank: the collective
  std::vector<double> total_bytes;          ///< per rank: the sum
  std::vector<std::int64_t> foreign_cells;  ///< per rank: foreign top cells it receives
  double max_bytes = 0, mean_bytes = 0;
};
ExchangeEstimate exchange_estimate(const CellGraph& graph, std::span<const std::int32_t> owner, int nparts,
                                   const ExchangeModel& model);

}  // namespace banyan::domain
