// The SPH module: density loop with the smoothing-length iteration (ghost), force loop with
// artificial viscosity and conduction, the CFL time-step and the Saitoh & Makino (2009)
// time-step limiter with wake-up of inactive neighbours. All of it runs as tasks over the
// cells of the space: the density and force loops one task per active leaf, gathering from the
// leaf's own cell and its neighbour cells and writing the leaf's particles only (each pair is
// computed from both sides, as in GADGET's per-particle neighbour gathering); the limiter one
// task per leaf beside an active one, waking that leaf's particles. On several MPI ranks a task
// computes for this rank's particles only and reads the proxies.
#pragma once

#include <array>
#include <atomic>
#include <cstdint>
#include <memory>
#include <vector>

#include "base/aligned.h"
#include "engine/physics_module.h"
#include "gravity/softening.h"
#include "hydro/eos.h"
#include "hydro/kernels.h"
#include "hydro/sph_interactions.h"
#include "scene/scene.h"
#include "timestep/timeline.h"

namespace banyan::hydro {

/// What raises the time-dependent viscosity (SPH:viscosity_switch): the convergence of the
/// flow (Morris & Monaghan 1997) or the rate at which it grows (Cullen & Dehnen 2010).
enum class ViscositySwitch { morris_monaghan, shock_rate };

/// The SPH settings a scene chooses (SPH section).
struct SphSettings {
  Kernel kernel = Kernel::cubic_spline;
  int dimension = 3;
  double eta = 1.2348;
  double h_tolerance = 1e-4;
  /// Newton steps of the h iteration up to this relative size are taken with the density
  /// moved to first order instead of another pass (0: always another pass).
  double h_newton_accept = 1e-3;
  double h_min = 0, h_max = 1e300;
  int max_iterations = 30;
  double cfl = 0.1;
  double alpha = 0.8, alpha_min = 0.1, alpha_max = 2, beta = 3, viscosity_length = 0.1;
  bool time_dependent_viscosity = true, balsara = true;
  /// SPH:viscosity_switch: what raises the time-dependent viscosity.
  ViscositySwitch viscosity_switch = ViscositySwitch::morris_monaghan;
  /// Artificial conduction: off, Price (2008) with one coefficient, or SPHENIX's switch.
  Conduction conduction = Conduction::off;
  /// The coefficient (Conduction::constant) or each particle's ceiling alpha_D,max (switched).
  double conduction_alpha = 1;
  /// Conduction::switched: the source strength and the floor of alpha_D.
  double conduction_beta = 1, conduction_alpha_min = 0;
  double u_min = 0;
  bool limiter = true;
  EquationOfState eos;
  /// Scheduler:sph_precision mixed: the SIMD density and force loops in float on dimensionless values.
  bool mixed_precision = false;
  /// The run's Offload:mode put the density and force loops on offload/ (batches of at least
  /// Offload:min_batch active particles; the ghost's iterations and the limiter stay on the CPU).
  bool offload = false;
  /// Gravity:adaptive_softening: the gas is softened by its kernel support with the kernel
  /// `softening`; the force loop adds the correction terms (Price & Monaghan 2007), times G.
  bool adaptive_softening = false;
  gravity::SofteningKind softening = gravity::SofteningKind::wendland_c2;
  double G = 1;

  static SphSettings from(const scene::Scene& scene);
};

/// A leaf's active particles as the limiter reads them: positions, supports H h and bins
/// (doubles, padded; padding bin +inf), their bounding box, largest support and smallest bin.
/// One buffer holds the five arrays, each `stride` = padded(n) long.
struct PackedActives {
  AlignedVector<double> data;
  std::size_t n = 0, stride = 0;
  const double* x() const { return data.data(); }
  const double* y() const { return data.data() + stride; }
  const double* z() const { return data.data() + 2 * stride; }
  const double* support() const { return data.data() + 3 * stride; }
  const double* bin() const { return data.data() + 4 * stride; }
  std::array<double, 3> lo{}, hi{};
  double reach = 0;
  int min_bin = 127;
};

class Sph final : public engine::PhysicsModule {
 public:
  /// Relative margin on the smoothing lengths when density pairs are built: the ghost's
  /// iteration may grow h by this much before the pairs must be rebuilt.
  static constexpr double kSearchSkin = 0.25;
  /// A drift changes ln h by at most this (the predicted h of a long drift stays bounded).
  static constexpr double kMaxDriftLogH = 0.2;

  Sph(const scene::Scene& scene, particles::Particles& particles, const timestep::TimeLine& timeline);
  std::string name() const override { return "SPH"; }
  double kernel_support_factor() const override { return info_.support_factor; }
  std::string_view kernel_name() const override { return hydro::kernel_name(settings_.kernel); }
  double neighbour_search_factor() const override { return info_.support_factor * (1 + kSearchSkin); }
  double smoothing_length_growth_bound() const override;
  void register_task_types(engine::TaskRegistry& registry) override;
  void add_pre_force_tasks(engine::StepTasks& step) override;
  bool pre_force_needs_rerun() override;
  void add_tasks(engine::StepTasks& step) override;
  void add_post_timestep_tasks(engine::StepTasks& step) override;
  std::vector<particles::Field> fields_read_across_cells(engine::CrossRead phase) const override;
  /// The density loop's dρ/dh and curl sums (the owner's ghost makes f and the Balsara switch of
  /// them), the force loop's signal velocity, neighbours' smallest bin, u Laplacian and largest
  /// viscosity (the owner's time-step and conduction switch).
  std::vector<particles::Field> fields_of_owners_only() const override {
    using particles::Field;
    return {Field::density_dh, Field::velocity_curl, Field::signal_velocity, Field::min_neighbour_bin,
            Field::internal_energy_laplacian, Field::neighbour_viscosity_max};
  }
  /// init_particle (the viscosity switch, the accumulators), the force loop's sums, the kicks'
  /// internal energy and conduction switch.
  std::vector<particles::Field> fields_written_from_forces() const override {
    using particles::Field;
    return {Field::viscosity_alpha,         Field::previous_velocity_divergence, Field::internal_energy_rate,
            Field::internal_energy_laplacian, Field::neighbour_viscosity_max,    Field::signal_velocity,
            Field::min_neighbour_bin,         Field::acceleration,               Field::internal_energy,
            Field::conduction_alpha};
  }
  /// The kick's u, from its rate; not with the conduction switch, which the closing kick
  /// advances from the owner's own sums (the u Laplacian, the neighbours' largest viscosity).
  std::vector<particles::Field> fields_of_kick() const override {
    if (settings_.conduction == Conduction::switched) return {};
    return {particles::Field::internal_energy};
  }
  /// init_particle's viscosity switch (and the last div v of the shock_rate switch's rate).
  std::vector<particles::Field> fields_of_init() const override {
    return {particles::Field::viscosity_alpha, particles::Field::previous_velocity_divergence};
  }
  /// The ghost's (finish_density, the adaptive softening's ζ): it runs on the owner alone.
  std::vector<particles::Field> fields_written_before_forces() const override {
    using particles::Field;
    return {Field::smoothing_length, Field::density,       Field::grad_h_term,  Field::velocity_divergence,
            Field::velocity_curl,    Field::density_dh,    Field::pressure,     Field::sound_speed,
            Field::balsara_switch,   Field::predicted_internal_energy,          Field::softening_correction};
  }
  std::vector<std::string> task_type_names() const override;
  void init_particle(particles::ParticleStore& store, std::size_t i) const override;
  double max_timestep(const particles::ParticleStore& store, std::size_t i) const override;
  double potential_energy(const particles::Particles&) const override { return 0; }
  void drift_cell(const space::Cell& cell, double dt, timestep::IntegerTime ti) override;
  /// Kicks u; the closing kick also advances the conduction switch over the step that ends.
  void kick_particle(particles::ParticleStore& store, std::size_t i, double half_dt, bool closing) const override;

  const SphSettings& settings() const { return settings_; }
  /// SPH:CFL_condition may change between steps: the next time-steps use it.
  void on_parameters_changed(const scene::Scene& scene) override { settings_.cfl = SphSettings::from(scene).cfl; }
  const KernelInfo& kernel() const { return info_; }

 private:
  /// A neighbour cell of a leaf and the periodic image its positions are seen at: shift =
  /// image * box per dimension (-1, 0 or 1 box lengths), the bits of the pair's shift. Eight
  /// bytes, not the shift's 32: every leaf keeps three lists of tens of these (the lists were
  /// a quarter of a hydro run's peak memory).
  struct Neighbour {
    space::CellIndex cell;
    std::array<std::int8_t, 3> image;
  };
  /// The shift of an image along one side (no product with a side that is not finite).
  static double shift_of(std::int8_t image, double side) { return image == 0 ? 0.0 : image * side; }
  /// What the loops read of a Neighbour: the cell and its shift.
  struct ShiftedNeighbour {
    space::CellIndex cell;
    std::array<double, 3> shift;
  };
  /// A leaf's neighbour list read as ShiftedNeighbour values.
  class Shifted {
   public:
    Shifted(const std::vector<Neighbour>& list, const std::array<double, 3>& box) : list_(&list), box_(box) {}
    class iterator {
     public:
      iterator(const Neighbour* p, const std::array<double, 3>* box) : p_(p), box_(box) {}
      ShiftedNeighbour operator*() const {
        const auto& b = *box_;
        return {p_->cell, {shift_of(p_->image[0], b[0]), shift_of(p_->image[1], b[1]), shift_of(p_->image[2], b[2])}};
      }
      iterator& operator++() {
        ++p_;
        return *this;
      }
      bool operator==(const iterator& o) const { return p_ == o.p_; }

     private:
      const Neighbour* p_;
      const std::array<double, 3>* box_;
    };
    iterator begin() const { return {list_->data(), &box_}; }
    iterator end() const { return {list_->data() + list_->size(), &box_}; }
    bool empty() const { return list_->empty(); }

   private:
    const std::vector<Neighbour>* list_;
    std::array<double, 3> box_;
  };
  Shifted shifted(const std::vector<Neighbour>& list) const { return {list, space_->settings().box}; }
  void density_init(const space::Cell& c);
  /// The "sph_density" task: the density sums of the leaf's active particles over its own cell
  /// and its neighbour cells (neighbours_), written to those particles only.
  void density_cell(space::CellIndex leaf);
  void ghost(space::CellIndex leaf);
  /// The "sph_force" task: the forces on the leaf's active particles from its own cell and its
  /// neighbour cells (force_neighbours_), written to those particles only.
  void force_cell(space::CellIndex leaf);
  /// The "sph_limiter" task: the leaf's inactive particles woken by the active ones of its own
  /// cell and its neighbour cells (limiter_neighbours_), written to those particles only.
  void limiter_leaf(space::CellIndex leaf);
  /// Density sums of particle i at smoothing length h over the leaf's neighbour cells.
  void density_of(std::size_t i, double h, space::CellIndex leaf, double* out) const;
  /// density_of() for every iterate {i, h, sums} of the ghost at once (the SIMD back end packs
  /// each neighbour cell once).
  template <class Iterates>
  void densities_at(Iterates& pending, space::CellIndex leaf) const;
  /// EOS, grad-h term, Balsara switch, viscosity of particle i once its density is final.
  void finish_density(std::size_t i);
  /// Adaptive softening: zeta of particle i at its final h over the leaf's neighbour cells
  /// (gravity::softening_dh_term; Price & Monaghan 2007, eq. 27).
  double softening_correction(std::size_t i, space::CellIndex leaf) const;
  /// Adaptive softening: the force loop's (G/2) zeta f of the leaf's `targets` (their h final),
  /// on the run's back end (the scalar reference: softening_correction()).
  void softening_corrections(std::span<const std::size_t> targets, space::CellIndex leaf);
  /// Cuts particle j's step for an active neighbour of bin bin_i; false when it did not need it.
  bool wake_up(std::size_t j, int bin_i);
  double predicted_u(std::size_t i, timestep::IntegerTime ti) const;
  /// Conduction::switched: alpha_D of particle i over the step of length dt that ends, from the
  /// force loop's laplace u and neighbour viscosity (then zeroed by init_particle).
  void advance_conduction_switch(particles::ParticleStore& store, std::size_t i, double dt) const;

  SphSettings settings_;
  KernelInfo info_;
  particles::Particles& particles_;
  const timestep::TimeLine& timeline_;
  const space::Space* space_ = nullptr;
  timestep::IntegerTime ti_ = 0;
  std::span<std::uint8_t> particles_changed_;  ///< the step's flags of leaves woken up
  engine::TaskTypeId t_init_ = 0, t_density_ = 0, t_ghost_ = 0, t_force_ = 0, t_limiter_ = 0;
  /// Per cell index, the neighbour cells of the density loop (and the ghost's iterations) and of
  /// the force loop (their pairs reach further: max(H_i, H_j)), filled for this rank's active
  /// leaves; and the active neighbour cells of the limiter, filled for this rank's leaves beside
  /// an active one (an inactive leaf may be woken).
  std::vector<std::vector<Neighbour>> neighbours_, force_neighbours_, limiter_neighbours_;
  /// The cells whose lists are filled; the leaves that take a limiter task.
  std::vector<space::CellIndex> neighbour_lists_, force_lists_, limiter_leaves_, limiter_tasks_;
  std::vector<double> search_radius_;               ///< per cell index: radius the pairs used
  /// The limiter's actives of a leaf, packed by the first limiter task of the step that reads
  /// it (its own or a neighbour's, up to some thirty of them): in the limiter's graph a leaf's
  /// actives stay as they are (a woken particle stays inactive, its step ending after now).
  const PackedActives& limiter_actives(space::CellIndex leaf);
  std::vector<PackedActives> limiter_actives_;  ///< per cell index
  /// Per cell index: 2 pass + 2 once limiter_actives_ holds this pass's actives, 2 pass + 1
  /// while a task packs them (the others pack their own copy meanwhile rather than wait).
  std::unique_ptr<std::atomic<std::int64_t>[]> limiter_packed_;
  std::size_t limiter_packed_size_ = 0;
  std::int64_t limiter_pass_ = 0;  ///< counts the steps with limiter tasks
  long long limiter_rebuild_ = -1;  ///< the space's rebuild_count() limiter_actives_ was packed for
  std::atomic<bool> rerun_{false};
};

}  // namespace banyan::hydro
