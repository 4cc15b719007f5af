// The gravity tree's walk (periodic images and the mesh's part included) and the opening
// criterion; the gathering, sub-trees and multipoles: gravity_tree_build.cpp; the interaction
// loops of a group: interactions.cpp; across ranks: gravity_tree_exchange.cpp.
// Design and references in gravity/gravity_tree.h; the formulas in gravity/p2p.h and multipole.h.
#include "gravity/gravity_tree.h"
#include "offload/kernels.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <numbers>
#include <stdexcept>
#include <string>
#include <type_traits>

#include "base/byte_io.h"
#include "base/error.h"
#include "gravity/interactions.h"
#include "gravity/p2p.h"
#include "hydro/kernels.h"

namespace banyan::gravity {

using particles::Field;
using space::Cell;
using space::CellIndex;
using space::kNoCell;
using O = ScalarOps<double>;

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

double int_pow(double x, int n) {
  double r = 1;
  for (int i = 0; i < n; ++i) r *= x;
  return r;
}

}  // namespace

struct GravityTree::Target {
  std::array<double, 3> lo{kInf, kInf, kInf}, hi{-kInf, -kInf, -kInf};
  double a_min = kInf;
  bool adaptive = false;
  double theta = 0.5;
  double softening_max = 0;  ///< adaptive softening: the largest kernel length of the targets

  void add(double x, double y, double z, double a_old, double softening = 0) {
    lo = {std::min(lo[0], x), std::min(lo[1], y), std::min(lo[2], z)};
    hi = {std::max(hi[0], x), std::max(hi[1], y), std::max(hi[2], z)};
    a_min = std::min(a_min, a_old);
    softening_max = std::max(softening_max, std::fabs(softening));
  }
};

struct GravityTree::Scratch : Interactions {
  std::vector<Ref> stack, frontier;
  std::vector<std::int32_t> groups, group_stack;
  /// P2P sources: buffer ranges and, periodic runs, their image shift.
  std::vector<SourceRange> p2p;
  /// Periodic runs: sub-tree leaves summed with the nearest image of every pair.
  std::vector<SourceRange> wrapped;
  /// Offload:mode: the groups of the leaf gathered into one launch.
  OffloadBatch batch;
};

namespace {

/// What is wrong with the TreePM settings of a periodic box (empty: nothing).
std::string periodic_settings_error(const GravitySettings& s) {
  // Only one image of a node may lie within r_cut of a target (see the file comment).
  if (!(s.a_smooth > 0) || !(s.r_cut_max > 0)) return "Gravity:a_smooth and Gravity:r_cut_max must be positive";
  if (!(2 * s.r_cut() < s.box))
    return "Gravity: r_cut = r_cut_max * a_smooth * L / mesh_side_length = " + std::to_string(s.r_cut()) +
           " must be below half the box (" + std::to_string(0.5 * s.box) + "): raise Gravity:mesh_side_length (now " +
           std::to_string(s.mesh_side) + ")";
  // P2P multiplies the softened pair by the split factors (p2p_short): exact beyond the
  // softening, off by 1 - chi_1(H / 2 r_s) inside it (8 % at H = r_s): the softening must
  // end well inside the split scale, as GADGET's and SWIFT's TreePM require.
  const double support = s.softening == SofteningKind::plummer ? s.plummer_newtonian_radius * s.epsilon
                                                               : softening_support(s.softening, s.epsilon);
  if (!(support < s.r_s()))
    return "Gravity:softening_length " + std::to_string(s.epsilon) + " reaches " + std::to_string(support) +
           ", beyond the TreePM split scale r_s = a_smooth L / mesh_side_length = " + std::to_string(s.r_s()) +
           ": lower the softening, raise Gravity:a_smooth or lower Gravity:mesh_side_length";
  return {};
}

}  // namespace

std::string GravitySettings::offload_gap() const {
  if (solver == Solver::direct) return "gravity (the direct sum is the accuracy reference: the CPU's double loops)";
  if (periodic) return "gravity (the offload loops have no TreePM short-range forms yet)";
  if (adaptive) return "gravity (the offload loops have no adaptive-softening form yet)";
  return "";
}

GravitySettings GravitySettings::from(const scene::Scene& scene) {
  const auto& p = scene.params;
  GravitySettings s;
  s.solver = p.get_string("Gravity", "solver") == "direct" ? Solver::direct : Solver::tree;
  s.opening = p.get_string("Gravity", "opening") == "adaptive" ? Opening::adaptive : Opening::geometric;
  s.theta = p.get_real("Gravity", "theta");
  s.max_relative_error = p.get_real("Gravity", "max_relative_error");
  s.order = static_cast<int>(p.get_int("Gravity", "multipole_order"));
  try {
    s.softening = softening_from_name(p.get_string("Gravity", "softening"));
  } catch (const std::invalid_argument& e) {
    throw InputError(std::string("Gravity:softening: ") + e.what());
  }
  s.epsilon = p.get_real("Gravity", "softening_length");
  s.adaptive = scene.modules.adaptive_softening;
  if (s.adaptive)
    s.gas_support_factor =
        hydro::kernel_info(hydro::kernel_from_name(p.get_string("SPH", "kernel")), scene.dimension).support_factor;
  s.G = scene.constants.G;
  s.mixed_precision = p.get_string("Scheduler", "precision") == "mixed";
  s.periodic = scene.boundary == scene::Boundary::periodic;
  s.mesh_side = static_cast<int>(p.get_int("Gravity", "mesh_side_length"));
  s.a_smooth = p.get_real("Gravity", "a_smooth");
  s.r_cut_max = p.get_real("Gravity", "r_cut_max");
  try {
    s.mesh_assignment = mesh_assignment_from_name(p.get_string("Gravity", "mesh_assignment"));
  } catch (const std::invalid_argument& e) {
    throw InputError(std::string("Gravity:mesh_assignment: ") + e.what());
  }
  if (s.periodic) {
    const auto& b = scene.box_size;
    if (b[0] > 0 && (scene.dimension != 3 || b[1] != b[0] || b[2] != b[0]))
      throw InputError(p.origin() + ": Scene:boundary periodic with Scene:self_gravity needs a cube in 3 dimensions (TreePM's "
                       "mesh is cubic); the box is " + std::to_string(b[0]) + " x " + std::to_string(b[1]) + " x " +
                       std::to_string(b[2]) + " in " + std::to_string(scene.dimension) + " dimension(s)");
    s.box = b[0];
    if (s.solver == Solver::direct)
      throw InputError("Gravity:solver: direct sums isolated gravity; a periodic box needs the tree (TreePM): "
                       "set Gravity:solver: tree or Scene:boundary: open");
    if (s.box > 0)
      if (const std::string e = periodic_settings_error(s); !e.empty()) throw InputError(p.origin() + ": " + e);
  }
  s.offload = offload::runtime().placement != offload::Placement::cpu && s.offload_gap().empty();
  return s;
}

GravityTree::GravityTree(const GravitySettings& settings) { set_settings(settings); }

void GravityTree::set_settings(const GravitySettings& s) {
  if (s.order < 1 || s.order > kMaxMultipoleOrder)
    throw InputError("Gravity:multipole_order " + std::to_string(s.order) + " is not in 1..4");
  if (!(s.theta >= 0) || !(s.first_step_theta >= 0) || !(s.max_relative_error > 0) || !(s.epsilon >= 0) ||
      s.group_size < 1 || s.leaf_size < 1)
    throw InputError("Gravity: theta, max_relative_error, softening_length or the group size out of range");
  if (s.periodic && s.box > 0) {
    if (const std::string e = periodic_settings_error(s); !e.empty()) throw InputError(e);
    const bool same = mesh_ && mesh_->settings().side == s.mesh_side && mesh_->settings().box == s.box &&
                      mesh_->settings().r_s == s.r_s() && mesh_->settings().assignment == s.mesh_assignment;
    if (!same) mesh_ = std::make_unique<PeriodicMesh>(MeshSettings{s.mesh_side, s.box, s.r_s(), s.mesh_assignment});
  } else {
    mesh_.reset();
  }
  settings_ = s;
  if (s.epsilon == 0)
    newtonian_radius_ = 0;
  else if (s.softening == SofteningKind::plummer)
    newtonian_radius_ = s.plummer_newtonian_radius * s.epsilon;
  else
    newtonian_radius_ = softening_support(s.softening, s.epsilon);
  // Potential of a unit mass at its own position: the self term the P2P loop adds (-1/epsilon
  // for every kernel, by the Plummer-equivalent lengths; 0 without softening).
  const SofteningLength len = softening_length(s.softening, s.epsilon);
  with_softening(s.softening, [&](auto k) {
    double f = 0;
    softened_kernel<O>(k, 0.0, len.h, len.h_inv, phi_self_, f);
  });
  // Multipoles built for another order must be rebuilt: force a new layout.
  rebuild_count_ = -1;
}

bool GravityTree::matches(const space::Space& space) const {
  return rebuild_count_ == space.rebuild_count() && cell_count_ == space.cells().size();
}

bool GravityTree::needs(CellIndex source, CellIndex target) const {
  const TopTarget& t = top_target_[std::size_t(target)];
  const std::int32_t root = top_summary_[std::size_t(source)];
  if (!t.any_active || root < 0 || source == target) return false;
  const bool adaptive = settings_.opening == Opening::adaptive;
  if (adaptive && t.unseeded) return true;  // the seed's geometric walk, then the real one
  const Target tg = test_for(t);
  const TreeNode& node = cell_nodes_[std::size_t(root)];
  if (!mesh_) return !accept(node, tg);
  // Periodic: as the walk decides at the top (beyond r_cut: never read; several images
  // within r_cut: opened; one: accepted or opened at its image).
  std::array<double, 3> shift{};
  switch (images(node, tg, shift)) {
    case Images::beyond_cut:
      return false;
    case Images::several:
      return true;
    default:
      return !accept(node, tg, shift);
  }
}

GravityTree::Target GravityTree::test_for(const TopTarget& t) const {
  Target tg;
  tg.lo = t.lo, tg.hi = t.hi, tg.a_min = t.a_min, tg.softening_max = t.softening_max;
  // As walk_leaf sets it for a leaf whose active particles all have a previous |a|.
  const bool adaptive = settings_.opening == Opening::adaptive;
  tg.adaptive = adaptive && t.a_min > 0;
  tg.theta = adaptive ? settings_.first_step_theta : settings_.theta;
  return tg;
}

std::function<bool(CellIndex)> GravityTree::needed_by(std::span<const std::size_t> targets) const {
  const bool adaptive = settings_.opening == Opening::adaptive;
  struct Block {
    TopTarget all{{kInf, kInf, kInf}, {-kInf, -kInf, -kInf}, kInf, 0, 0, 0};  ///< its targets together
    Target target;        ///< needs()'s test of `all`
    bool grouped = true;  ///< false: some target's test differs in kind (first step): each is tested
    std::vector<CellIndex> members;
  };
  std::vector<Block> blocks;
  if (mesh_) {  // periodic: the images make the test another; each target in turn
    Block b;
    b.grouped = false;
    for (std::size_t t : targets) b.members.push_back(CellIndex(t));
    blocks.push_back(std::move(b));
  } else {
    const int nx = std::max(1, top_dims_[0]), ny = std::max(1, top_dims_[1]);
    const int bx = (nx + 3) / 4, by = (ny + 3) / 4;
    std::vector<std::int32_t> block_of;  // block key -> index into blocks
    for (std::size_t t : targets) {
      const TopTarget& tt = top_target_[t];
      if (!tt.any_active) continue;  // needs() is false for it
      const int i = int(t % std::size_t(nx)), j = int((t / std::size_t(nx)) % std::size_t(ny)),
                k = int(t / (std::size_t(nx) * std::size_t(ny)));
      const std::size_t key = std::size_t(i / 4) + std::size_t(bx) * (std::size_t(j / 4) + std::size_t(by) * std::size_t(k / 4));
      if (key >= block_of.size()) block_of.resize(key + 1, -1);
      if (block_of[key] < 0) block_of[key] = std::int32_t(blocks.size()), blocks.emplace_back();
      Block& b = blocks[std::size_t(block_of[key])];
      b.members.push_back(CellIndex(t));
      // As needs() builds each target's test: the same kind for every member, or none grouped.
      if (adaptive && (tt.unseeded || !(tt.a_min > 0))) b.grouped = false;
      for (int d = 0; d < 3; ++d)
        b.all.lo[d] = std::min(b.all.lo[d], tt.lo[d]), b.all.hi[d] = std::max(b.all.hi[d], tt.hi[d]);
      b.all.a_min = std::min(b.all.a_min, tt.a_min);
      b.all.softening_max = std::max(b.all.softening_max, tt.softening_max);
    }
    for (Block& b : blocks) b.target = test_for(b.all);
  }
  return [this, blocks = std::move(blocks)](CellIndex source) {
    const std::int32_t root = top_summary_[std::size_t(source)];
    if (root < 0) return false;
    const TreeNode& node = cell_nodes_[std::size_t(root)];
    for (const Block& b : blocks) {
      if (b.grouped && accept(node, b.target)) continue;  // accepted for each member: none needs it
      for (CellIndex t : b.members)
        if (needs(source, t)) return true;
    }
    return false;
  };
}

bool GravityTree::accept(const TreeNode& node, const Target& t, const std::array<double, 3>& shift) const {
  double gap2 = 0, d2 = 0;
  for (int k = 0; k < 3; ++k) {
    // The node at its image (shift 0 outside periodic runs: the same bits).
    const double lo = node.lo[k] + shift[k], hi = node.hi[k] + shift[k], com = node.com[k] + shift[k];
    const double gap = std::max({0.0, lo - t.hi[k], t.lo[k] - hi});
    const double dc = std::max({0.0, com - t.hi[k], t.lo[k] - com});
    gap2 += gap * gap;
    d2 += dc * dc;
  }
  // Safety: the particle boxes are apart (never the target, nor a cell holding it), the
  // expansion converges, and every pair is beyond the softening (M2P is Newtonian).
  if (!(gap2 > 0)) return false;
  const double d = std::sqrt(d2);
  if (!(d > node.r_max)) return false;
  // (Adaptive softening: every pair is beyond the larger of the two lengths.)
  const double newtonian = settings_.adaptive ? std::max(t.softening_max, node.softening_max) : newtonian_radius_;
  if (std::max(std::sqrt(gap2), d - node.r_max) < newtonian) return false;
  if (!t.adaptive) return node.size < t.theta * d;
  // Relative criterion (Springel 2005, eq. 18), with 2 r_max < d as a backstop.
  if (!(2 * node.r_max < d)) return false;
  const int p = settings_.order;
  double error;
  if (settings_.error_estimate == ErrorEstimate::bound) {
    const double gap = d - node.r_max;
    error = node.error_first / (int_pow(d, p + 1) * gap * gap);
  } else {
    const double d_inv = 1 / d;
    error = int_pow(d_inv, p + 3) * (node.error_first + node.error_next * d_inv);
  }
  return settings_.G * error < settings_.max_relative_error * t.a_min;
}

GravityTree::Images GravityTree::images(const TreeNode& node, const Target& t, std::array<double, 3>& shift) const {
  const double L = settings_.box, r_cut = settings_.r_cut();
  double gap2 = 0;
  bool one = true;
  for (int k = 0; k < 3; ++k) {
    const double nh = 0.5 * (node.hi[k] - node.lo[k]), th = 0.5 * (t.hi[k] - t.lo[k]);
    const double d = 0.5 * (node.lo[k] + node.hi[k]) - 0.5 * (t.lo[k] + t.hi[k]);
    shift[k] = -L * std::nearbyint(d / L);
    const double gap = std::max(0.0, std::fabs(d + shift[k]) - nh - th);
    gap2 += gap * gap;
    // The next image is at least L - |d| - nh - th >= L/2 - nh - th away.
    one = one && nh + th + r_cut < 0.5 * L;
  }
  if (gap2 > r_cut * r_cut) return Images::beyond_cut;
  return one ? Images::one_image : Images::several;
}

void GravityTree::prepare_mesh(double m_max, std::int64_t n) {
  if (mesh_) mesh_->set_mass_unit(m_max, n);
}

void GravityTree::clear_mesh() {
  if (mesh_) mesh_->clear();
}

std::span<std::int64_t> GravityTree::mesh_sums() {
  return mesh_ ? mesh_->mass_sums() : std::span<std::int64_t>{};
}

void GravityTree::solve_mesh() {
  if (!mesh_) return;
  transform_mesh();
  for (int f = 0; f < 4; ++f) mesh_field(f);
}

void GravityTree::transform_mesh() {
  if (!mesh_) return;
  mesh_mass_ = mesh_->total_mass();
  mesh_->transform();
}

void GravityTree::mesh_field(int f) {
  if (mesh_) mesh_->field(f);
}

void GravityTree::add_mesh(Scratch& s) const {
  const double r_s = settings_.r_s();
  const double self = 1 / (std::sqrt(std::numbers::pi) * r_s);
  const double background = mesh_mass_ * 4 * std::numbers::pi * r_s * r_s / (settings_.box * settings_.box * settings_.box);
  for (std::size_t t = 0; t < s.slot.size(); ++t) {
    const MeshField f = mesh_->interpolate(s.tx[t], s.ty[t], s.tz[t]);
    s.ax[t] += f.ax, s.ay[t] += f.ay, s.az[t] += f.az;
    s.pot[t] += f.pot + s.tm[t] * self + background;
  }
}

void GravityTree::add_wrapped(Scratch& s, SofteningLength len, double inv_2rs) const {
  const double L = settings_.box;
  with_softening(settings_.softening, [&](auto kernel) {
    using Kernel = decltype(kernel);
    for (std::size_t t = 0; t < s.slot.size(); ++t) {
      double ax = 0, ay = 0, az = 0, pot = 0;
      for (const auto& rg : s.wrapped)
        for (std::uint32_t j = rg.first; j < rg.first + rg.count; ++j) {
          double d[3] = {s.tx[t] - x_[j], s.ty[t] - y_[j], s.tz[t] - z_[j]};
          for (double& c : d) c -= L * std::nearbyint(c / L);
          p2p_short<O, Kernel>(d[0], d[1], d[2], m_[j], len.h, len.h_inv, inv_2rs, ax, ay, az, pot);
        }
      s.ax[t] += ax, s.ay[t] += ay, s.az[t] += az, s.pot[t] += pot;
    }
  });
}

void GravityTree::compute_leaf(const space::Space& space, particles::Particles& particles, CellIndex leaf) {
  thread_local Scratch s;
  if (space.cells()[leaf].size() == 0) return;
  if (settings_.solver == Solver::direct)
    direct_leaf(leaf, particles, s);
  else
    walk_leaf(space, leaf, &particles, s, WalkOutput::particles);
}

bool GravityTree::needs_seed(CellIndex leaf) const {
  if (settings_.solver != Solver::tree || settings_.opening != Opening::adaptive) return false;
  const TreeNode& ln = cell_nodes_[leaf];
  for (std::uint32_t k = ln.first; k < ln.first + ln.count; ++k)
    if (origin_[k].active && !(origin_[k].a_old > 0)) return true;
  return false;
}

void GravityTree::seed_leaf(const space::Space& space, CellIndex leaf) {
  thread_local Scratch s;
  if (space.cells()[leaf].size() == 0) return;
  walk_leaf(space, leaf, nullptr, s, WalkOutput::seed);
}

void GravityTree::walk_leaf(const space::Space& space, CellIndex leaf, particles::Particles* particles,
                            Scratch& s, WalkOutput output) {
  const bool seed = output == WalkOutput::seed;
  const auto& cells = space.cells();
  const TreeNode& ln = cell_nodes_[leaf];
  Target tl;
  std::size_t n_active = 0;
  const bool adaptive = settings_.adaptive;
  for (std::uint32_t k = ln.first; k < ln.first + ln.count; ++k)
    if (origin_[k].active) tl.add(x_[k], y_[k], z_[k], origin_[k].a_old, adaptive ? softening_[k] : 0.0), ++n_active;
  if (n_active == 0) return;
  // Offload:mode: the leaf's groups in one launch of the offload loops (offload_gap() is empty).
  const bool batched = settings_.offload && offload::takes(n_active);
  if (batched) s.batch.clear();
  // No previous acceleration for some active particle (the first step, unseeded), or the seed
  // itself: geometric for the leaf.
  tl.adaptive = !seed && settings_.opening == Opening::adaptive && tl.a_min > 0;
  tl.theta = settings_.opening == Opening::adaptive ? settings_.first_step_theta : settings_.theta;

  // Walk 1, space cells, for the whole leaf.
  const bool periodic = mesh_ != nullptr;
  std::array<double, 3> shift{0, 0, 0};
  s.stack.clear();
  s.frontier.clear();
  s.shared.clear();
  s.shared_shift.clear();
  for (std::size_t t = top_root_.size(); t-- > 0;)
    if (top_root_[t] >= 0) s.stack.push_back({top_root_[t], -1});
  while (!s.stack.empty()) {
    const Ref r = s.stack.back();
    s.stack.pop_back();
    Images im = Images::one_image;
    if (periodic && (im = images(cell_nodes_[r.cell], tl, shift)) == Images::beyond_cut) continue;
    if (im == Images::one_image && accept(cell_nodes_[r.cell], tl, shift)) {
      s.shared.push_back(cell_multipole(std::size_t(r.cell)));
      if (periodic) s.shared_shift.push_back(shift);
    } else if (std::size_t(r.cell) >= cell_count_) {  // a foreign top cell's node
      const ForeignCell& f = foreign_[std::size_t(r.cell) - cell_count_];
      if (!f.whole)
        throw std::logic_error("gravity walk: leaf " + std::to_string(leaf) +
                               " opens a foreign top cell that was not fetched (GravityTree::needs is wrong)");
      if (f.leaf)
        s.frontier.push_back({r.cell, 0});
      else
        for (std::int32_t k = f.child_count; k-- > 0;)
          s.stack.push_back({foreign_children_[std::size_t(f.child_first + k)], -1});
    } else if (const Cell& c = cells[r.cell]; !c.is_leaf()) {
      for (int k = space::kMaxChildren; k-- > 0;)
        if (c.children[k] != kNoCell && cells[c.children[k]].size()) s.stack.push_back({c.children[k], -1});
    } else {
      s.frontier.push_back({r.cell, 0});
    }
  }

  // Walk 2, per group: the sub-tree leaves of this leaf with active particles.
  const SofteningLength len = softening_length(settings_.softening, settings_.epsilon);
  const double phi_self = phi_self_;
  const SubTree& st = sub_[leaf];
  WalkCounters counted;
  // Target groups: the largest sub-tree nodes of at most group_size particles (or leaves).
  s.groups.clear();
  s.group_stack.assign(1, 0);
  while (!s.group_stack.empty()) {
    const std::int32_t k = s.group_stack.back();
    s.group_stack.pop_back();
    const TreeNode& nd = st.nodes[k];
    if (nd.child_count == 0 || nd.count <= std::uint32_t(settings_.group_size))
      s.groups.push_back(k);
    else
      for (int c = nd.child_count; c-- > 0;) s.group_stack.push_back(nd.child_first + c);
  }
  for (const std::int32_t gi : s.groups) {
    const TreeNode& g = st.nodes[gi];
    Target tg;
    tg.adaptive = tl.adaptive;
    tg.theta = tl.theta;
    s.clear_targets();
    for (std::uint32_t k = g.first; k < g.first + g.count; ++k)
      if (origin_[k].active) {
        tg.add(x_[k], y_[k], z_[k], origin_[k].a_old, adaptive ? softening_[k] : 0.0);
        s.add_target(k, x_[k], y_[k], z_[k], m_[k]);
        if (adaptive) s.th.push_back(softening_[k]);
      }
    if (s.slot.empty()) continue;
    s.own.clear();
    s.own_shift.clear();
    s.p2p.clear();
    s.wrapped.clear();
    s.stack.assign(s.frontier.rbegin(), s.frontier.rend());
    while (!s.stack.empty()) {
      const Ref r = s.stack.back();
      s.stack.pop_back();
      const SubTree& sub = sub_[r.cell];
      const TreeNode& nd = sub.nodes[r.sub];
      Images im = Images::one_image;
      if (periodic && (im = images(nd, tg, shift)) == Images::beyond_cut) continue;
      if (im == Images::one_image && accept(nd, tg, shift)) {
        s.own.push_back(multipole_of(r));
        if (periodic) s.own_shift.push_back(shift);
      } else if (nd.child_count == 0) {
        if (im == Images::one_image)
          s.p2p.push_back({nd.first, nd.count, periodic ? shift : std::array<double, 3>{0, 0, 0}});
        else
          s.wrapped.push_back({nd.first, nd.count, {0, 0, 0}});
      } else {
        for (int k = nd.child_count; k-- > 0;) s.stack.push_back({r.cell, nd.child_first + k});
      }
    }
    // The P2P sources: those runs of the buffer, at their images (read in place).
    std::size_t ns = 0;
    for (const auto& rg : s.p2p) ns += rg.count;
    const double inv_2rs = periodic ? 0.5 / settings_.r_s() : 0.0;
    const Sources src{x_.data(), y_.data(), z_.data(), m_.data(), ns, adaptive ? softening_.data() : nullptr, s.p2p};
    const std::uint64_t nt = s.slot.size();
    if (batched) {
      s.batch.add_group(s, src, settings_.order);
    } else {
      run_interactions(s, src, settings_, settings_.order, len, phi_self, inv_2rs);
      if (periodic) {
        if (!s.wrapped.empty()) add_wrapped(s, len, inv_2rs);
        add_mesh(s);
      }
      deliver(particles, s, seed);
    }
    for (const auto& rg : s.wrapped) ns += rg.count;
    counted.p2p += nt * ns;
    counted.m2p += nt * (s.shared.size() + s.own.size());
    counted.targets += nt;
    counted.groups += 1;
  }
  if (batched && s.batch.groups()) {
    s.batch.run(s, settings_, settings_.order, len, phi_self);
    deliver(particles, s, seed);
  }
  count(counted);
}

void GravityTree::deliver(particles::Particles* particles, const Scratch& s, bool seed) {
  if (!seed) return scatter(*particles, s);
  // Only the particles without a previous |a| take the estimate (the others' are better).
  for (std::size_t t = 0; t < s.slot.size(); ++t) {
    double& a_old = origin_[s.slot[t]].a_old;
    if (!(a_old > 0)) a_old = settings_.G * std::sqrt(s.ax[t] * s.ax[t] + s.ay[t] * s.ay[t] + s.az[t] * s.az[t]);
  }
}

void GravityTree::direct_leaf(CellIndex leaf, particles::Particles& particles, Scratch& s) {
  const TreeNode& ln = cell_nodes_[leaf];
  s.clear_targets();
  s.shared.clear();
  s.own.clear();
  for (std::uint32_t k = ln.first; k < ln.first + ln.count; ++k)
    if (origin_[k].active) {
      s.add_target(k, x_[k], y_[k], z_[k], m_[k]);
      if (settings_.adaptive) s.th.push_back(softening_[k]);
    }
  if (s.slot.empty()) return;
  const SofteningLength len = softening_length(settings_.softening, settings_.epsilon);
  const double phi_self = phi_self_;
  // The direct sum is the accuracy reference: double whatever Scheduler:precision says.
  GravitySettings exact = settings_;
  exact.mixed_precision = false;
  run_interactions(s,
                   {x_.data(), y_.data(), z_.data(), m_.data(), x_.size(),
                    settings_.adaptive ? softening_.data() : nullptr},
                   exact, 1, len, phi_self, 0.0);
  scatter(particles, s);
  WalkCounters counted;
  counted.p2p = s.slot.size() * x_.size();
  counted.targets = s.slot.size();
  counted.groups = 1;
  count(counted);
}

void GravityTree::scatter(particles::Particles& particles, const Scratch& s) const {
  const double G = settings_.G;
  for (std::size_t t = 0; t < s.slot.size(); ++t) {
    const Origin& o = origin_[s.slot[t]];
    auto& store = particles.species[o.species];
    store.data<double>(Field::acceleration, 0)[o.index] += G * s.ax[t];
    store.data<double>(Field::acceleration, 1)[o.index] += G * s.ay[t];
    store.data<double>(Field::acceleration, 2)[o.index] += G * s.az[t];
    if (store.has(Field::potential)) store.data<double>(Field::potential)[o.index] += G * s.pot[t];
  }
}

void GravityTree::count(const WalkCounters& c) {
  p2p_.fetch_add(c.p2p, std::memory_order_relaxed);
  m2p_.fetch_add(c.m2p, std::memory_order_relaxed);
  targets_.fetch_add(c.targets, std::memory_order_relaxed);
  groups_.fetch_add(c.groups, std::memory_order_relaxed);
}

WalkCounters GravityTree::counters() const {
  return {p2p_.load(), m2p_.load(), targets_.load(), groups_.load()};
}

void GravityTree::reset_counters() { p2p_ = 0, m2p_ = 0, targets_ = 0, groups_ = 0; }

void GravityTree::compute_all(const space::Space& space, particles::Particles& particles,
                              timestep::IntegerTime ti) {
  if (!matches(space)) on_rebuild(space);
  if (mesh_) {
    double m_max = 0;
    std::int64_t n = 0;
    for (const auto& store : particles.species) {
      for (std::size_t i = 0; i < store.size(); ++i) m_max = std::max(m_max, store.data<double>(Field::masses)[i]);
      n += std::int64_t(store.size());
    }
    prepare_mesh(m_max, n);
    clear_mesh();
  }
  for (CellIndex t : space.top_cells()) build(space, particles, t, ti);
  solve_mesh();
  // As the engine's init_forces: the active particles' accumulators start from zero (after
  // build(), which read their previous accelerations).
  for (auto& store : particles.species)
    for (std::size_t i = 0; i < store.size(); ++i) {
      if (store.data<std::int64_t>(Field::ti_end)[i] != ti) continue;
      for (int d = 0; d < 3; ++d) store.data<double>(Field::acceleration, d)[i] = 0;
      if (store.has(Field::potential)) store.data<double>(Field::potential)[i] = 0;
    }
  for (CellIndex l : space.leaves())
    if (needs_seed(l)) seed_leaf(space, l);
  for (CellIndex l : space.leaves()) compute_leaf(space, particles, l);
}

}  // namespace banyan::gravity
