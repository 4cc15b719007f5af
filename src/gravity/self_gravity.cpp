#include "gravity/self_gravity.h"

#include <algorithm>
#include <cmath>
#include <iostream>
#include <limits>

#include "base/mpi.h"

namespace banyan::gravity {

using particles::Field;

namespace {
const char* build_name(Solver s) { return s == Solver::direct ? "grav_gather" : "grav_multipoles"; }
const char* force_name(Solver s) { return s == Solver::direct ? "grav_direct" : "grav_walk"; }
}  // namespace

SelfGravity::SelfGravity(const scene::Scene& scene, particles::Particles& particles,
                         const timestep::TimeLine&, const ExternalPotential* external)
    : particles_(particles),
      external_(external),
      tree_(GravitySettings::from(scene)),
      eta_(scene.params.get_real("Gravity", "eta")) {}

void SelfGravity::register_task_types(engine::TaskRegistry& registry) {
  const Solver solver = tree_.settings().solver;
  build_type_ = registry.register_type(build_name(solver), [this](const engine::Task& t, int) {
    tree_.build(*space_, particles_, t.ci, ti_);
  });
  force_type_ = registry.register_type(force_name(solver), [this](const engine::Task& t, int) {
    tree_.compute_leaf(*space_, particles_, t.ci);
  });
  if (fetches_foreign()) {
    // Several ranks: the foreign top cells fetched whole, built as their owners built them.
    foreign_type_ = registry.register_type("grav_foreign_tree", [this](const engine::Task& t, int) {
      tree_.build_foreign(space::CellIndex(t.payload));
    });
    foreign_ready_type_ = registry.register_type("grav_foreign_ready", [](const engine::Task&, int) {});
  }
  if (tree_.settings().periodic) {
    mesh_type_ = registry.register_type("grav_mesh", [this](const engine::Task&, int) { tree_.transform_mesh(); });
    mesh_field_type_ = registry.register_type(
        "grav_mesh_field", [this](const engine::Task& t, int) { tree_.mesh_field(int(t.payload)); });
    mesh_ready_type_ = registry.register_type("grav_mesh_ready", [](const engine::Task&, int) {});
  }
  if (seeds()) {
    seed_type_ = registry.register_type(
        "grav_seed", [this](const engine::Task& t, int) { tree_.seed_leaf(*space_, t.ci); });
  }
}

bool SelfGravity::fetches_foreign() const { return tree_.settings().solver == Solver::tree && mpi::size() > 1; }

bool SelfGravity::seeds() const {
  return tree_.settings().solver == Solver::tree && tree_.settings().opening == Opening::adaptive;
}

std::vector<std::string> SelfGravity::task_type_names() const {
  std::vector<std::string> names = {build_name(tree_.settings().solver), force_name(tree_.settings().solver)};
  if (fetches_foreign()) names.insert(names.end(), {"grav_foreign_tree", "grav_foreign_ready"});
  if (tree_.settings().periodic) names.insert(names.end(), {"grav_mesh", "grav_mesh_field", "grav_mesh_ready"});
  if (seeds()) names.push_back("grav_seed");
  return names;
}

void SelfGravity::on_rebuild(const space::Space& space) {
  space_ = &space;
  tree_.on_rebuild(space);
}

void SelfGravity::prepare_across_ranks(const engine::RankReducer& reducer) {
  if (!tree_.settings().periodic || !space_) return;
  // The mesh's fixed-point unit, the same on every rank: from the largest mass and the count
  // of particles, over the ranks (exact: a maximum and an integer sum).
  double m_max = 0;
  std::int64_t n = 0;
  // The particles this rank owns: those of its top cells (a rank also holds proxies).
  for (auto top : space_->top_cells()) {
    if (!space_->is_local(top)) continue;
    const auto& c = space_->cells()[top];
    for (int s = 0; s < particles::kSpeciesCount; ++s) {
      if (!c.count[s]) continue;
      const double* m = particles_.species[s].data<double>(Field::masses);
      for (std::size_t i = c.first[s]; i < c.first[s] + c.count[s]; ++i) m_max = std::max(m_max, m[i]);
      n += std::int64_t(c.count[s]);
    }
  }
  std::int64_t counts[1] = {n};
  double maxima[1] = {m_max};
  reducer.sum(counts);
  reducer.max(maxima);
  tree_.prepare_mesh(maxima[0], counts[0]);
}

void SelfGravity::combine_across_ranks(const engine::RankReducer& reducer) {
  if (tree_.settings().periodic) reducer.sum(tree_.mesh_sums());
}

void SelfGravity::add_pre_force_tasks(engine::StepTasks& step) {
  space_ = &step.space;
  ti_ = step.ti;
  if (!tree_.matches(step.space)) tree_.on_rebuild(step.space);
  const auto& cells = step.space.cells();
  // The tree: this rank's top cells (the others' come from their owners); the direct sum's
  // gathering: every particle held.
  const bool all = tree_.settings().solver == Solver::direct;
  // Periodic runs: each build assigns its particles to the mesh, emptied here first (on every
  // rank, with particles or not: the ranks' meshes are summed before the force graph).
  tree_.clear_mesh();
  const bool settle = tree_.settings().adaptive && !step.leaf_settled.empty();
  for (auto top : step.space.top_cells()) {
    if (!cells[top].size() || !(all || step.space.is_local(top))) continue;
    const auto t = step.graph.add_task(build_type_, top, -1, 0, double(cells[top].size()));
    // Adaptive softening: the gas softening is the support of the smoothing length the SPH
    // ghosts of this step settle, so the build of a top cell follows the ghosts of its leaves.
    if (!settle) continue;
    auto leaves = [&](auto&& self, space::CellIndex c) -> void {
      if (cells[c].is_leaf()) {
        if (step.leaf_settled[c] >= 0) step.graph.add_dependency(step.leaf_settled[c], t);
        return;
      }
      for (auto k : cells[c].children)
        if (k != space::kNoCell) self(self, k);
    };
    leaves(leaves, top);
  }
}

void SelfGravity::add_tasks(engine::StepTasks& step) {
  space_ = &step.space;
  ti_ = step.ti;
  const auto& cells = step.space.cells();
  const double n_total = double(particles_.total());
  const bool direct = tree_.settings().solver == Solver::direct;
  // Several ranks: every walk may read every fetched foreign top cell, built first (one task
  // each, joined by one empty task so that the walks need one dependency, not one per cell).
  engine::TaskId foreign_ready = -1;
  // Periodic runs: the mesh's FFTs (of the mass summed over the ranks) before every walk: the
  // forward transform, then the four output meshes at once, joined by one empty task.
  engine::TaskId mesh = -1;
  if (tree_.settings().periodic && !step.active_leaves.empty()) {
    const double n3 = std::pow(double(tree_.settings().mesh_side), 3), fft = 10.0 * n3 * std::log2(n3);
    const auto forward = step.graph.add_task(mesh_type_, -1, -1, 0, fft);
    mesh = step.graph.add_task(mesh_ready_type_);
    for (int f = 0; f < 4; ++f) {
      const auto t = step.graph.add_task(mesh_field_type_, -1, -1, std::uint64_t(f), fft);
      step.graph.add_dependency(forward, t);
      step.graph.add_dependency(t, mesh);
    }
  }
  if (!direct && !tree_.fetched().empty() && !step.active_leaves.empty()) {
    foreign_ready = step.graph.add_task(foreign_ready_type_);
    for (auto top : tree_.fetched()) {
      const auto t = step.graph.add_task(foreign_type_, -1, -1, std::uint64_t(top), 1000.0 * cells_weight(top));
      step.graph.add_dependency(t, foreign_ready);
    }
  }
  for (auto leaf : step.active_leaves) {
    const double n = double(cells[leaf].size());
    const auto t = step.graph.add_task(force_type_, leaf, -1, 0, direct ? n * n_total : n * 1000.0);
    step.graph.add_dependency(step.forces_begin[leaf], t);
    step.graph.add_dependency(t, step.forces_end[leaf]);
    // Other modules (SPH force tasks) accumulate into the same particles: lock the leaf.
    step.graph.add_write(t, leaf);
    if (foreign_ready >= 0) step.graph.add_dependency(foreign_ready, t);
    if (mesh >= 0) step.graph.add_dependency(mesh, t);
    // The adaptive criterion's first step: |a| estimated by a geometric walk first (writes only
    // the tree's copy of the leaf, so it needs no lock and nothing but the builds, already run).
    if (seeds() && tree_.needs_seed(leaf)) {
      const auto s = step.graph.add_task(seed_type_, leaf, -1, 0, n * 1000.0);
      step.graph.add_dependency(s, t);
      if (foreign_ready >= 0) step.graph.add_dependency(foreign_ready, s);
    }
  }
}

double SelfGravity::max_timestep(const particles::ParticleStore& store, std::size_t i) const {
  const GravitySettings& set = tree_.settings();
  double eps = set.epsilon;
  // Adaptive softening: a gas particle's Plummer-equivalent length from its kernel support.
  if (set.adaptive && store.species() == particles::Species::gas)
    eps = set.gas_support_factor * store.data<double>(Field::smoothing_length)[i] /
          with_softening(set.softening, [](auto k) { return decltype(k)::kLengthPerEpsilon; });
  const double a =
      std::hypot(store.data<double>(Field::acceleration, 0)[i], store.data<double>(Field::acceleration, 1)[i],
                 store.data<double>(Field::acceleration, 2)[i]);
  if (!(eps > 0) || !(a > 0)) return std::numeric_limits<double>::infinity();
  return std::sqrt(2 * eta_ * eps / a);
}

double SelfGravity::potential_energy(const particles::Particles& particles) const {
  double e = 0;
  for (const auto& store : particles.species) {
    if (store.empty() || !store.has(Field::potential)) continue;
    const double* m = store.data<double>(Field::masses);
    const double* phi = store.data<double>(Field::potential);
    for (std::size_t i = 0; i < store.size(); ++i) {
      double self = phi[i];
      if (external_)
        self -= external_
                    ->field_at({store.data<double>(Field::coordinates, 0)[i],
                                store.data<double>(Field::coordinates, 1)[i],
                                store.data<double>(Field::coordinates, 2)[i]})
                    .potential;
      e += m[i] * self;
    }
  }
  return 0.5 * e;
}

}  // namespace banyan::gravity
