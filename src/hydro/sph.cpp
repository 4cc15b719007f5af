// The SPH module: settings, task types, and the drift and kick of the SPH variables; the loops
// are in sph_density.cpp (density, ghost) and sph_force.cpp (force, limiter), their shared
// packing in sph_loops.h.
#include "hydro/sph.h"
#include "offload/kernels.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>

#include "base/error.h"
#include "hydro/sph_loops.h"

namespace banyan::hydro {

using namespace detail;

SphSettings SphSettings::from(const scene::Scene& s) {
  const auto& p = s.params;
  SphSettings o;
  o.kernel = kernel_from_name(p.get_string("SPH", "kernel"));
  o.dimension = s.dimension;
  o.eta = p.get_real("SPH", "resolution_eta");
  o.h_tolerance = p.get_real("SPH", "h_tolerance");
  o.h_newton_accept = p.get_real("SPH", "h_newton_accept");
  double box_min = 1e300;
  for (int d = 0; d < s.dimension; ++d) box_min = std::min(box_min, s.box_size[d]);
  // Default h_max: the support stays below a third of the smallest periodic box side (the
  // neighbour search covers adjacent top-level cells only; 0.3 leaves a margin for drifts);
  // for open boxes the same fraction of the initial domain.
  const auto info = kernel_info(o.kernel, s.dimension);
  o.h_max = p.get_real_opt("SPH", "h_max").value_or(0.3 * box_min / info.support_factor);
  o.h_min = p.get_real("SPH", "h_min_ratio") * p.get_real("Gravity", "softening_length");
  o.max_iterations = static_cast<int>(p.get_int("SPH", "max_ghost_iterations"));
  o.cfl = p.get_real("SPH", "CFL_condition");
  o.alpha = p.get_real("SPH", "viscosity_alpha");
  o.alpha_min = p.get_real("SPH", "viscosity_alpha_min");
  o.alpha_max = p.get_real("SPH", "viscosity_alpha_max");
  o.beta = p.get_real("SPH", "viscosity_beta");
  o.viscosity_length = p.get_real("SPH", "viscosity_length");
  o.time_dependent_viscosity = s.modules.time_dependent_viscosity;
  o.viscosity_switch = s.modules.viscosity_shock_rate ? ViscositySwitch::shock_rate : ViscositySwitch::morris_monaghan;
  o.balsara = p.get_bool("SPH", "balsara_switch");
  o.conduction = !s.modules.conduction                 ? Conduction::off
                 : s.modules.time_dependent_conduction ? Conduction::switched
                                                       : Conduction::constant;
  o.conduction_alpha = p.get_real("SPH", "conduction_alpha");
  o.conduction_beta = p.get_real("SPH", "conduction_beta");
  o.conduction_alpha_min = p.get_real("SPH", "conduction_alpha_min");
  o.u_min = p.get_real("SPH", "minimal_internal_energy");
  o.limiter = p.get_bool("SPH", "timestep_limiter") && !s.time.global_timestep;
  o.eos = EquationOfState::from_parameters(p);
  o.mixed_precision = p.get_string("Scheduler", "sph_precision") == "mixed";
  o.offload = offload::runtime().placement != offload::Placement::cpu;
  o.adaptive_softening = s.modules.adaptive_softening;
  if (o.adaptive_softening) o.softening = gravity::softening_from_name(p.get_string("Gravity", "softening"));
  o.G = s.constants.G;
  return o;
}

Sph::Sph(const scene::Scene& scene, particles::Particles& particles, const timestep::TimeLine& timeline)
    : settings_(SphSettings::from(scene)),
      info_(kernel_info(settings_.kernel, scene.dimension)),
      particles_(particles),
      timeline_(timeline) {
  auto& gas = particles_.gas();
  double* h = gas.data<double>(Field::smoothing_length);
  for (std::size_t i = 0; i < gas.size(); ++i) h[i] = std::clamp(h[i], settings_.h_min, settings_.h_max);
  if (gas.has(Field::viscosity_alpha)) {
    double* a = gas.data<double>(Field::viscosity_alpha);
    for (std::size_t i = 0; i < gas.size(); ++i)
      if (a[i] == 0) a[i] = settings_.alpha;
  }
}

std::vector<std::string> Sph::task_type_names() const {
  std::vector<std::string> n = {"sph_density_init", "sph_density", "sph_ghost", "sph_force"};
  if (settings_.limiter) n.push_back("sph_limiter");
  return n;
}

void Sph::register_task_types(engine::TaskRegistry& r) {
  auto cell = [this](const engine::Task& t) -> const space::Cell& { return space_->cells()[t.ci]; };
  t_init_ = r.register_type("sph_density_init",
                            [this, cell](const engine::Task& t, int) { density_init(cell(t)); });
  t_density_ = r.register_type("sph_density", [this](const engine::Task& t, int) { density_cell(t.ci); });
  t_ghost_ = r.register_type("sph_ghost", [this](const engine::Task& t, int) { ghost(t.ci); });
  t_force_ = r.register_type("sph_force", [this](const engine::Task& t, int) { force_cell(t.ci); });
  if (settings_.limiter)
    t_limiter_ = r.register_type("sph_limiter", [this](const engine::Task& t, int) { limiter_leaf(t.ci); });
}

// ---------------------------------------------------------------------------------------
// Drift and kick of the SPH variables
// ---------------------------------------------------------------------------------------

void Sph::drift_cell(const space::Cell& c, double dt, timestep::IntegerTime ti) {
  // Predicted quantities of every gas particle at tick ti (SWIFT's drift of h and rho):
  // dh/dt = h div v / d, drho/dt = -rho div v; v and u predicted from their mid-step values.
  Gas g(particles_.gas());
  auto& gas = particles_.gas();
  const int dim = settings_.dimension;
  const double tb = timeline_.time_base();
  const double* vel[3] = {gas.data<double>(Field::velocities, 0), gas.data<double>(Field::velocities, 1),
                          gas.data<double>(Field::velocities, 2)};
  // The EOS resolved once per leaf (its formulas inline in the loop); one exponential a
  // particle: rho scales as h^-dim.
  dispatch_eos(settings_.eos.type, [&](auto eos_functions) {
    using EF = decltype(eos_functions);
    for (std::size_t i = c.first[0]; i < c.first[0] + c.count[0]; ++i) {
      const double w = std::clamp(g.div_v[i] * dt / dim, -kMaxDriftLogH, kMaxDriftLogH);
      const double e = std::exp(w);
      g.h[i] = std::clamp(g.h[i] * e, settings_.h_min, settings_.h_max);
      const double since_mid = (double(ti - g.ti_begin[i]) - 0.5 * double(g.ti_end[i] - g.ti_begin[i])) * tb;
      for (int d = 0; d < 3; ++d) g.v[d][i] = vel[d][i] + g.a[d][i] * since_mid;
      g.u_pred[i] = std::max(g.u[i] + g.u_dt[i] * since_mid, settings_.u_min);
      if (g.rho[i] > 0) {
        const double e_dim = dim == 1 ? e : dim == 2 ? e * e : e * e * e;
        g.rho[i] /= e_dim;
        g.p[i] = EF::template pressure<ScalarOps<double>>(settings_.eos, g.rho[i], g.u_pred[i]);
        g.c[i] = EF::template sound_speed<ScalarOps<double>>(settings_.eos, g.rho[i], g.u_pred[i]);
      }
    }
  });
}

double Sph::smoothing_length_growth_bound() const { return std::exp(kMaxDriftLogH) * (1 + 1e-12); }

void Sph::kick_particle(particles::ParticleStore& store, std::size_t i, double half_dt, bool closing) const {
  if (store.species() != particles::Species::gas) return;
  double& u = store.data<double>(Field::internal_energy)[i];
  u = std::max(u + store.data<double>(Field::internal_energy_rate)[i] * half_dt, settings_.u_min);
  if (closing && settings_.conduction == Conduction::switched) advance_conduction_switch(store, i, 2 * half_dt);
}

void Sph::advance_conduction_switch(particles::ParticleStore& store, std::size_t i, double dt) const {
  // SPHENIX's switch (Borrow et al. 2022, section 2.3), from the force loop that ends the step:
  //   d alpha_D/dt = beta H laplace(u) / sqrt(u) - (alpha_D - alpha_min) v_sig / H,
  // laplace u_i = 2 sum_j m_j (u_i - u_j) / rho_j (dW_i/dr) / r (Brookshaw 1985; the force
  // loop's sum, LaplacianInternalEnergy, is half of it), H the kernel support and v_sig the
  // particle's largest signal velocity. The source is signed: it raises alpha_D where u is
  // below its neighbours' (a cold particle beside hot ones) and lowers it at a hot peak; a
  // pair takes the pressure-weighted mean of the two, so the hot particle's value rules. The
  // decay is integrated implicitly (stable for any step). Then alpha_D stays within
  // [alpha_min, alpha_max (1 - max_j alpha_j B_j / viscosity_alpha_max)]: off where viscosity
  // acts on a neighbour (a shock), so that conduction does not carry a blast's energy out
  // ahead of it. The coefficient is used by the next force loop.
  double* alpha_d = store.data<double>(Field::conduction_alpha);
  double* laplace_sum = store.data<double>(Field::internal_energy_laplacian);
  double* viscosity_max = store.data<double>(Field::neighbour_viscosity_max);
  const double u = store.data<double>(Field::internal_energy)[i];
  const double H = info_.support_factor * store.data<double>(Field::smoothing_length)[i];
  const double v_sig = store.data<double>(Field::signal_velocity)[i];
  const double source = u > 0 ? settings_.conduction_beta * H * 2 * laplace_sum[i] / std::sqrt(u) : 0.0;
  const double decay = v_sig / H;  // 1 / tau_D
  double a = (alpha_d[i] + dt * (source + settings_.conduction_alpha_min * decay)) / (1 + dt * decay);
  a = std::max(a, settings_.conduction_alpha_min);
  double ceiling = settings_.conduction_alpha;
  if (settings_.time_dependent_viscosity)
    ceiling *= std::max(0.0, 1 - viscosity_max[i] / settings_.alpha_max);
  alpha_d[i] = std::isfinite(a) ? std::min(a, ceiling) : a;  // a NaN stays: check_finite names the particle
}

}  // namespace banyan::hydro
