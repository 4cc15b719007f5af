// The self-gravity tree: multipoles of every cell (P2M on leaves, M2M upwards) and, per active
// leaf, a walk that sorts the tree into cells far enough for M2P and leaves near enough for P2P,
// then applies both lists in tight loops over the leaf's active particles. Engine-free: the
// SelfGravity module (gravity/self_gravity.h) calls build() and compute_leaf() from its tasks, and
// the tests and benchmarks call the very same functions.
//
// Tree. The space's cells (top-level grid + octree, space/space.h) are the upper tree. Their leaves
// hold up to Scheduler:cell_split_size particles and, with SPH, are never narrower than twice the
// search radius: from tens to hundreds of particles, which is coarse for gravity, where a leaf that
// cannot be accepted costs a P2P with all its particles. So each space leaf gets a private octree
// of its own down to GravitySettings::leaf_size particles (the "gravity sub-tree"), rebuilt every
// step with its multipoles. Its leaves are the P2P sources; its largest nodes of at most group_size
// particles are the target groups of the walk. Nothing of it is visible to the engine: tasks stay
// one per active space leaf.
//
// Storage. build() gathers positions, masses, activity and the previous |a| of every particle
// (both species, gas first) into one structure-of-arrays buffer, in tree order: every cell's and
// every sub-node's particles are one contiguous range of it. P2P sources are then a few runs of
// it (gravity::SourceRange), read in place, and the walk reads nothing of the particle stores.
//
// Walk (Barnes & Hut 1986, Nature 324, 446, with Barnes' 1990 grouping, J. Comput. Phys. 87, 161:
// one walk for a group of targets). For an active space leaf L a first walk over the space cells
// accepts the cells that pass the opening criterion for the whole of L (the box of its active
// particles) and leaves the rest as a frontier of space leaves; then, for every target group g of
// L holding active particles, a second walk from that frontier accepts sub-tree nodes for the box
// of g's active particles and collects the sub-tree leaves that are not accepted for P2P.
// Acceptance for L implies acceptance for g (g's box lies in L's; the a_min of g is >= that of L),
// so sharing the first list loses nothing. The lists are then applied in two tight loops over the
// group's active particles (P2P over the sources' runs, M2P over the accepted multipoles).
//
// Opening criteria, for a cell C (centre of mass z, particles within r_max of z, particle bounding
// box B) and a target box T, d = distance from z to the nearest point of T:
//  - safety, always: B and T do not touch (so never C = an ancestor of the target, nor the target
//    itself); d > r_max (the expansion converges); the closest possible pair, max(gap(B, T),
//    d - r_max), lies beyond the softening support (M2P is Newtonian; Plummer softening is never
//    Newtonian: there we ask for 10 epsilon, where Newtonian and softened forces differ by 1.5 %);
//  - geometric: size / d < theta, size = 2 r_max (default) or the cell's width (CellSize);
//  - adaptive (GADGET's relative criterion, Springel 2005, MNRAS 364, 1105, eq. 18; Springel et
//    al. 2021, MNRAS 506, 2871, sec. 2.3): G * estimated M2P force error < max_relative_error *
//    a_min, a_min the smallest |a| of the target's active particles at their previous step, and,
//    as a backstop keeping the estimate meaningful, 2 r_max < d. The estimate (ErrorEstimate) is
//    m2p_force_error_estimate (the first omitted term, after Dehnen 2014 and Schaller et al. 2024,
//    MNRAS 530, 2378) plus the Salmon & Warren (1994) bound on the term after it. Where a leaf has
//    an active particle with no previous acceleration (|a| = 0: the first step), seed_leaf()
//    first estimates |a| with the geometric criterion at theta = first_step_theta (0.5) and the
//    real walk then uses the adaptive criterion, so the first forces already have the accuracy
//    asked for (GADGET-2 repeats its first tree force computation for the same reason). Without
//    the seed (compute_leaf alone) such a leaf uses the geometric criterion.
//
// Choices measured (Plummer sphere, N = 3e4, scalar ScalarOps<double> formulas; bench_gravity):
//  - size = 2 r_max rather than the width: the same cost per accuracy within ~10 % on the Plummer
//    sphere, but the width lets a cell whose centre of mass sits near its edge be accepted with
//    r_max/d near 1: on the uniform sphere at theta 0.9 the largest error was 0.29 (order 1) with
//    the width, 0.07 with r_max.
//  - leaf_size 64, group_size 128: with the scalar formulas (an order-2 M2P costs a few P2P)
//    16 and 64 were the best; with the SIMD back end, whose float P2P runs at several times the
//    double M2P's rate per interaction, larger leaves and groups are faster, as accurate or more,
//    and hold fewer sub-tree multipoles (tests/bench/README.md "Gravity sub-tree leaves").
//  - two_terms: the first omitted term alone is zero for cells whose odd moments vanish (two equal
//    masses), so from tolerance 1e-4 on the 99th percentile stopped falling (4e-4 at 1e-4 and at
//    1e-5); with the next term bounded it falls with the tolerance (1.2e-4, 3e-5), and per cost it
//    beats the geometric criterion (p99 5e-4 at ~40 us per particle, against 1e-3 at ~46 us).
//
// Several ranks: each builds its own top cells; the foreign ones arrive as summaries and, where
// a local walk may open them, whole (see begin_foreign(), gravity_tree_exchange.cpp and
// domain/top_exchange.h).
//
// Periodic boxes (TreePM; Scene:boundary periodic): the walks sum the short-range force
// (gravity/short_range.h) over the nearest image of every node within r_cut of the target (the
// particle box's periodic gap; nodes beyond are skipped whole), the mesh (gravity/mesh.h) adds the
// long-range force. A node is accepted, or its particles taken as P2P sources, with one image
// shift (a multiple of L) only when no other image can lie within r_cut (its half-width, the
// target's and r_cut below L/2); a sub-tree leaf that is not so small (sparse scenes) is summed
// with the nearest image of every pair instead.
//
// Adaptive softening (Gravity:adaptive_softening; Price & Monaghan 2007): gas particles are softened
// by their SPH kernel support, pairs by the mean of both kernels (gravity/p2p.h); a node is
// accepted only beyond the largest softening of its particles and of the targets.
// Not included: Ewald summation (periodic gravity is TreePM). FMM (M2L) and
// the symmetric (Newton's third law) form of P2P.
#pragma once

#include <array>
#include <atomic>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <memory>
#include <span>
#include <vector>

#include "base/aligned.h"
#include "gravity/mesh.h"
#include "gravity/multipole.h"
#include "gravity/multipole_pool.h"
#include "gravity/softening.h"
#include "particles/particle_store.h"
#include "scene/scene.h"
#include "space/space.h"
#include "timestep/timeline.h"

namespace banyan::gravity {

/// Gravity:solver.
enum class Solver { tree, direct };
/// Gravity:opening.
enum class Opening { geometric, adaptive };
/// What the geometric criterion compares with theta * d.
enum class CellSize {
  r_max,  ///< 2 r_max: the diameter of the sphere about the centre of mass holding the particles
  width,  ///< the cell's nominal width (Barnes & Hut 1986)
};

/// How the adaptive criterion estimates the M2P force error of a cell at distance d (order p).
enum class ErrorEstimate {
  /// m2p_force_error_estimate: the first omitted term, c_{p+1} (p+2) |T^(p+1)| / d^(p+3). It is
  /// zero whenever T^(p+1) vanishes by symmetry (two equal masses have no odd moments), and
  /// such cells are then accepted however close: the error stops falling with the tolerance.
  first_term,
  /// first_term plus a bound on the next term, (p+3) B_{p+2} / d^(p+4) (Legendre series,
  /// Salmon & Warren 1994): never zero for a cell with extent.
  two_terms,
  /// m2p_force_error_bound: the rigorous bound (p+2) B_{p+1} / (d^(p+1) (d - r_max)^2).
  bound,
};

/// Settings of the gravity solver, from the Gravity section (and a few that have no key).
struct GravitySettings {
  Solver solver = Solver::tree;
  Opening opening = Opening::geometric;
  double theta = 0.5;
  double max_relative_error = 1e-3;
  int order = 2;
  SofteningKind softening = SofteningKind::wendland_c2;
  /// Plummer-equivalent softening length.
  double epsilon = 0.01;
  /// Newton's constant, applied once per particle.
  double G = 1;
  /// Scheduler:precision mixed: the SIMD P2P loop in float on coordinates relative to the target
  /// group (M2P and the scalar reference loops are double whatever this says).
  bool mixed_precision = true;
  /// No key: geometric size measure (r_max: robust where the width is not; see the file comment).
  CellSize cell_size = CellSize::r_max;
  /// No key: largest number of particles in a leaf of the gravity sub-tree: the P2P granularity
  /// of the sources (see the file comment).
  int leaf_size = 64;
  /// No key: largest number of particles of a target group (a sub-tree node) that shares one walk.
  int group_size = 128;
  /// No key: the adaptive criterion's error estimate (see the file comment for the choice).
  ErrorEstimate error_estimate = ErrorEstimate::two_terms;
  /// No key: theta of the first step of the adaptive criterion (no previous acceleration).
  double first_step_theta = 0.5;
  /// Gravity:adaptive_softening (hydro on): a gas particle's softening kernel length is its SPH
  /// kernel support, gas_support_factor h; collisionless particles keep epsilon's.
  bool adaptive = false;
  double gas_support_factor = 0;
  /// No key: Plummer softening is treated as Newtonian beyond this many epsilon.
  double plummer_newtonian_radius = 10;
  /// Periodic TreePM (Scene:boundary periodic): the cube's side L (0 while the box is unknown).
  bool periodic = false;
  double box = 0;
  /// Gravity:mesh_side_length, Gravity:a_smooth (r_s = a_smooth L / N), Gravity:r_cut_max (r_cut
  /// = r_cut_max r_s), Gravity:mesh_assignment.
  int mesh_side = 64;
  double a_smooth = 1.25;
  double r_cut_max = 6;
  MeshAssignment mesh_assignment = MeshAssignment::tsc;
  double r_s() const { return a_smooth * box / mesh_side; }
  double r_cut() const { return r_cut_max * r_s(); }
  /// Empty when the walk's interactions have an offload form (offload/: P2P and M2P of the tree
  /// in an open box with fixed softening); else why they stay on the CPU.
  std::string offload_gap() const;
  /// The run offloads the walk's interactions (the engine's Offload:mode and offload_gap()).
  bool offload = false;

  /// From the scene's Gravity section and constants; throws InputError on a bad choice.
  static GravitySettings from(const scene::Scene& scene);
};

/// Interactions done since the last reset (for the benchmarks): target-source pairs.
struct WalkCounters {
  std::uint64_t p2p = 0;      ///< particle-particle interactions
  std::uint64_t m2p = 0;      ///< multipole-particle interactions
  std::uint64_t targets = 0;  ///< active particles that got forces
  std::uint64_t groups = 0;   ///< target groups walked
};

/// Geometry of a cell or sub-tree node, as the walk reads it.
struct TreeNode {
  std::array<double, 3> com{};         ///< centre of mass (of the multipole)
  double r_max = 0;                    ///< largest distance of a particle from com (exact)
  std::array<double, 3> lo{}, hi{};    ///< bounding box of the particles
  double size = 0;                     ///< what the geometric criterion compares (CellSize)
  double error_first = 0;              ///< the adaptive estimate's first-term coefficient (see ErrorEstimate)
  double error_next = 0;               ///< two_terms: (p+3) B_{p+2}, the next term's coefficient
  double softening_max = 0;            ///< adaptive softening: the largest kernel length of its particles
  std::uint32_t first = 0, count = 0;  ///< range in the gathered buffer
  std::int32_t child_first = -1;       ///< sub-tree nodes: index of the first child (children consecutive)
  std::int32_t child_count = 0;
};

/// The gravity tree and solver (see the file comment).
class GravityTree {
 public:
  explicit GravityTree(const GravitySettings& settings);
  GravityTree(const GravityTree&) = delete;
  GravityTree& operator=(const GravityTree&) = delete;

  const GravitySettings& settings() const { return settings_; }
  /// Changes the settings (between steps; tests and benchmarks).
  void set_settings(const GravitySettings& settings);

  /// Lays out the buffer and the per-cell storage after the space was (re)built.
  void on_rebuild(const space::Space& space);
  /// True when on_rebuild ran for this space's current cells.
  bool matches(const space::Space& space) const;

  /// Phase 1, one top-level cell: gathers its particles (drifted positions, masses, activity at
  /// tick ti, previous |a|), builds the sub-trees of its leaves and the multipoles of all its
  /// cells bottom-up (P2M on sub-tree nodes, M2M on space cells; Dehnen 2002); periodic runs:
  /// assigns them to the mesh (after clear_mesh()). Direct solver: the gathering only. Top-level
  /// cells are independent: one task each.
  void build(const space::Space& space, const particles::Particles& particles, space::CellIndex top,
             timestep::IntegerTime ti);
  /// Phase 2, one leaf: adds G times the acceleration and potential of every particle (tree walk,
  /// or direct sum over all particles) to the leaf's active particles. Needs build() of every
  /// top-level cell first. Writes only the leaf's particles.
  void compute_leaf(const space::Space& space, particles::Particles& particles, space::CellIndex leaf);
  /// True when the adaptive criterion has no previous |a| for some active particle of the leaf
  /// (after build(): the first step): seed_leaf() should run before compute_leaf().
  bool needs_seed(space::CellIndex leaf) const;
  /// Phase 2a, one leaf: the previous |a| of the leaf's active particles that have none, from a
  /// walk with the geometric criterion (theta = first_step_theta). Writes only the tree's copy of
  /// the leaf's particles (not the store); needs build() of every top-level cell.
  void seed_leaf(const space::Space& space, space::CellIndex leaf);

  /// One force computation at tick ti as the engine does it, serially (tests, benchmarks):
  /// build() of every top-level cell, the active particles' acceleration and potential zeroed
  /// (the engine's init_forces), compute_leaf() of every leaf. The previous accelerations in the
  /// store are the adaptive criterion's |a_old|.
  /// With the seed where needs_seed() says so, and the mesh of a periodic run, as the engine does.
  void compute_all(const space::Space& space, particles::Particles& particles, timestep::IntegerTime ti);

  // Several ranks (domain/top_exchange.h). The tree solver builds the local top cells only;
  // a foreign top cell is known by its summary (top-level multipole and the box of its active
  // particles) and, when a local walk may open it, whole (every cell, sub-tree and particle
  // position, as its owner built them), so that walks are those of one rank, bit for bit.
  /// Drops the foreign top cells of the previous exchange.
  void begin_foreign();
  /// Appends the summary of local top cell `top` (after build()); false when it is empty.
  bool pack_summary(space::CellIndex top, std::vector<std::byte>& out) const;
  /// Takes the summary of foreign top cell `top`.
  void unpack_summary(space::CellIndex top, std::span<const std::byte> in);
  /// True when a walk for some active leaf of top cell `target` may open top cell `source`: the
  /// opening criterion fails for the box and the smallest previous |a| of all of the target's
  /// active particles (acceptance for it implies acceptance for each leaf and group inside it),
  /// or some target has no previous |a| (the first step of the adaptive criterion: its seed).
  bool needs(space::CellIndex source, space::CellIndex target) const;
  /// needs(source, t) for some t of `targets` (top cells), as a test of the source: the
  /// targets in blocks of 4 x 4 x 4 top cells, each block tested first as one target (the union
  /// of its active targets' boxes, the smallest a_min, the largest softening): acceptance for
  /// it implies acceptance for each of them (every term of accept() is monotone in the box, a_min
  /// and the softening), so the answer is needs()'s, with a few tests where the cells of a rank
  /// far from the source were each tested (O(top cells^2) a step). Open boxes; periodic ones
  /// test each target. `targets` must outlive the test.
  std::function<bool(space::CellIndex source)> needed_by(std::span<const std::size_t> targets) const;
  /// Appends local top cell `top` whole: its cells depth-first, their sub-trees, its particles.
  void pack_whole(const space::Space& space, space::CellIndex top, std::vector<std::byte>& out) const;
  /// Takes foreign top cell `top` whole (after its summary).
  void unpack_whole(space::CellIndex top, std::span<const std::byte> in);
  /// The foreign top cells received whole by the last exchange, in arrival order.
  const std::vector<space::CellIndex>& fetched() const { return fetched_; }
  /// One fetched top cell: its sub-trees and multipoles built from its owner's particles (as
  /// build() built them there); walks need it. Top cells are independent: one task each.
  void build_foreign(space::CellIndex top);
  /// Particles of a top cell (local, or foreign after its summary arrived).
  std::size_t particles_in(space::CellIndex top) const { return top_target_count(top); }
  /// Particles of the foreign top cells held whole (after an exchange).
  std::size_t foreign_particles() const { return x_.size() - local_buffer_; }

  // Periodic runs: the mesh part (gravity/mesh.h).
  /// The mesh's fixed-point mass unit for particles of mass at most m_max, n in all (of every rank).
  void prepare_mesh(double m_max, std::int64_t n);
  /// Empties the mass mesh: before the builds, each of which assigns its top cell's particles.
  void clear_mesh();
  /// The mass mesh in fixed point, to be summed over ranks between the builds and solve_mesh.
  std::span<std::int64_t> mesh_sums();
  /// The potential and accelerations of the (summed) mass mesh: transform_mesh(), then
  /// mesh_field(0..3).
  void solve_mesh();
  /// The "grav_mesh" task: the mass mesh's transform times the Green's function.
  void transform_mesh();
  /// A "grav_mesh_field" task, after transform_mesh(): output mesh f (0 phi, 1..3 a_x..a_z); the
  /// four are independent.
  void mesh_field(int f);
  /// The mesh of a periodic run (null otherwise).
  const PeriodicMesh* mesh() const { return mesh_.get(); }

  /// Multipole of space cell c (after build()).
  Multipole multipole(space::CellIndex c) const { return unpack(cell_multipole(std::size_t(c)), settings_.order); }
  /// Geometry of space cell c (after build()).
  const TreeNode& node(space::CellIndex c) const { return cell_nodes_[c]; }
  /// Number of sub-tree nodes of space leaf c (1: the leaf was not split).
  std::size_t sub_tree_size(space::CellIndex c) const { return sub_[c].nodes.size(); }

  WalkCounters counters() const;
  void reset_counters();

 private:
  struct SubTree {
    std::vector<TreeNode> nodes;  ///< node 0: the whole leaf; children consecutive
    MultipolePool multipoles;  ///< of nodes 1, 2, ... (node 0's is the leaf cell's)
  };
  /// A node of the walk: a space cell (sub < 0) or node `sub` of space leaf `cell`'s sub-tree.
  struct Ref {
    std::int32_t cell, sub;
  };
  struct Target;
  struct Scratch;
  /// What a walk must know of a top cell's active particles beyond its own rank: their box, the
  /// smallest previous |a|, and whether one has none (needs()).
  struct TopTarget {
    std::array<double, 3> lo{}, hi{};
    double a_min = 0;
    double softening_max = 0;  ///< adaptive softening: the largest kernel length of the active ones
    std::uint8_t any_active = 0, unseeded = 0;
  };
  /// The test needs() makes of a top cell's active particles (their box, a_min, softening).
  Target test_for(const TopTarget& t) const;
  /// A node of a foreign top cell's tree, at index cell_count_ + k of the per-cell arrays.
  struct ForeignCell {
    std::int32_t child_first = -1, child_count = 0;  ///< range of foreign_children_
    std::uint8_t leaf = 1;                           ///< a space leaf: its sub-tree is sub_[index]
    std::uint8_t whole = 0;                          ///< 0: the summary only (a walk must accept it)
    std::uint8_t dim = 3;                            ///< leaves: dimensions carrying positions
    double width = 0;                                ///< inner cells: the largest side
  };
  std::int32_t add_foreign_node(const TreeNode& node, const Multipole& mp, ForeignCell f);

  /// A walk's results for the targets of s: into the particles, or (seed) their |a| estimate.
  void deliver(particles::Particles* particles, const Scratch& s, bool seed);
  void build_cell(const space::Space& space, const particles::Particles& particles, space::CellIndex c,
                  timestep::IntegerTime ti);
  void gather_leaf(const space::Cell& cell, const particles::Particles& particles, std::uint32_t offset,
                   timestep::IntegerTime ti);
  /// The sub-tree of the leaf at index c of the per-cell arrays, over buffer [first, first + n).
  void build_sub_tree(std::uint32_t first, std::uint32_t n, int dim, std::size_t c);
  /// A space leaf's node and multipole from its sub-tree (cell_nodes_[c].first/count set).
  void build_leaf(std::size_t c, int dim);
  /// An inner cell's node and multipole from its non-empty children (M2M), first/count set.
  void combine_children(std::size_t c, std::span<const std::int32_t> kids, double width);
  /// Dimensions that carry positions in a cell (1D and 2D scenes keep the others at 0).
  static int dimensions(const space::Cell& cell);
  std::uint32_t top_target_count(space::CellIndex top) const {
    const std::int32_t s = top_summary_[std::size_t(top)];
    return s < 0 ? 0 : cell_nodes_[std::size_t(s)].count;
  }
  void finish_node(TreeNode& node, const Multipole& mp, double width) const;
  /// Whether `node` (at its image node + shift in periodic runs) may be taken as a multipole for
  /// `target`.
  bool accept(const TreeNode& node, const Target& target, const std::array<double, 3>& shift = {0, 0, 0}) const;
  /// Periodic runs: how the images of `node` lie about the target (beyond_cut: none within
  /// r_cut; one_image: one, at node + shift; several: more may be, the node must be opened).
  enum class Images { beyond_cut, one_image, several };
  Images images(const TreeNode& node, const Target& target, std::array<double, 3>& shift) const;

  const TreeNode& node_of(Ref r) const { return r.sub < 0 ? cell_nodes_[r.cell] : sub_[r.cell].nodes[r.sub]; }
  /// The packed multipole of a node (PackedMultipole).
  const double* multipole_of(Ref r) const {
    return r.sub <= 0 ? cell_multipole(std::size_t(r.cell)) : sub_[r.cell].multipoles.at(std::size_t(r.sub - 1));
  }
  /// The packed multipole of the cell at index c of the per-cell arrays (an empty cell: a zero one).
  const double* cell_multipole(std::size_t c) const {
    const std::int32_t s = multipole_slot_[c];
    return s < 0 ? empty_multipole_.data() : multipoles_.at(std::size_t(s));
  }
  void store_cell_multipole(std::size_t c, const Multipole& mp) { multipoles_.store(std::size_t(multipole_slot_[c]), mp); }
  /// Where a walk's results go: added to the store's particles, or (seed) their G |a| kept as
  /// the previous acceleration.
  enum class WalkOutput { particles, seed };
  void walk_leaf(const space::Space& space, space::CellIndex leaf, particles::Particles* particles,
                 Scratch& s, WalkOutput output);
  void direct_leaf(space::CellIndex leaf, particles::Particles& particles, Scratch& s);
  void scatter(particles::Particles& particles, const Scratch& s) const;
  void count(const WalkCounters& c);

  GravitySettings settings_;
  double newtonian_radius_ = 0;  ///< M2P only where every pair is at least this far apart
  double phi_self_ = 0;          ///< softened potential of a unit mass at r = 0
  // Layout (on_rebuild).
  std::size_t cell_count_ = 0;
  long long rebuild_count_ = -1;
  std::array<int, 3> top_dims_{1, 1, 1};  ///< the top grid (needed_by's blocks)
  std::vector<std::uint32_t> cell_offset_;  ///< start of each cell's range in the buffer
  // The gathered buffer, in tree order.
  AlignedVector<double> x_, y_, z_, m_;
  /// Adaptive softening only (empty otherwise): each particle's kernel length, signed: > 0 a
  /// gas particle's support, <= 0 minus a collisionless particle's fixed length (gravity/p2p.h).
  AlignedVector<double> softening_;
  /// The buffer's arrays, in the order they are sorted and exchanged.
  std::vector<AlignedVector<double>*> buffers() {
    std::vector<AlignedVector<double>*> b = {&x_, &y_, &z_, &m_};
    if (settings_.adaptive) b.push_back(&softening_);
    return b;
  }
  std::vector<const AlignedVector<double>*> buffers() const {
    std::vector<const AlignedVector<double>*> b = {&x_, &y_, &z_, &m_};
    if (settings_.adaptive) b.push_back(&softening_);
    return b;
  }
  /// Where a buffer entry came from (species, index), its activity and previous |a|.
  struct Origin {
    std::uint32_t index;
    std::uint8_t species;
    std::uint8_t active;
    double a_old;
  };
  std::vector<Origin> origin_;
  // Per space cell. A multipole (0.5 kB at order 2) is stored for the non-empty cells only: a top grid laid
  // over a centrally concentrated scene (the Plummer sphere) is mostly empty cells, whose
  // multipoles were most of the tree's memory. Slots are fixed by on_rebuild (the builds of
  // the top cells run concurrently and each writes its own cells' slots).
  std::vector<std::int32_t> multipole_slot_;  ///< index into multipoles_, -1: an empty cell
  MultipolePool multipoles_;
  std::size_t local_multipoles_ = 0;          ///< slots of this rank's cells (foreign nodes follow)
  std::vector<double> empty_multipole_;       ///< what an empty cell reads: a zero packed multipole
  std::vector<TreeNode> cell_nodes_;
  std::vector<SubTree> sub_;  ///< leaves only
  // Top cells.
  std::vector<std::int32_t> top_root_;    ///< where walks enter each top cell (-1: empty or unknown)
  std::vector<std::int32_t> top_summary_; ///< the node needs() tests (local: the cell; foreign: its summary)
  std::vector<space::CellIndex> fetched_; ///< foreign top cells received whole
  std::vector<std::uint8_t> top_local_;   ///< built on this rank (all of them on one rank)
  std::vector<TopTarget> top_target_;     ///< local: from build(); foreign: from the summaries
  // Foreign top cells (several ranks): their nodes follow the local cells in cell_nodes_,
  // multipoles_ and sub_, their particles the local ones in the buffer.
  std::size_t local_buffer_ = 0;
  std::vector<ForeignCell> foreign_;
  std::vector<std::int32_t> foreign_children_;
  // Periodic runs.
  std::unique_ptr<PeriodicMesh> mesh_;
  double mesh_mass_ = 0;
  /// The walks' additions to a target's potential beyond the mesh's: its own Gaussian
  /// (+m/(sqrt(pi) r_s)) and the background's (+M 4 pi r_s^2 / L^3) (Hernquist et al. 1991).
  void add_mesh(Scratch& s) const;
  /// Adds the short-range P2P of the sub-tree leaves in s.wrapped, nearest image per pair.
  void add_wrapped(Scratch& s, SofteningLength len, double inv_2rs) const;
  // Counters.
  std::atomic<std::uint64_t> p2p_{0}, m2p_{0}, targets_{0}, groups_{0};
};

}  // namespace banyan::gravity
