#include "scene/scene.h"

#include <sstream>

#include "base/error.h"

namespace banyan::scene {

namespace {
/// Whether a key's value differs from its table default (used_parameters.yml and checkpoints
/// list every key, so a key "given" is one whose value is not the default).
bool differs_from_default(const Parameters& p, std::string_view section, std::string_view key) {
  for (const ParamSpec& spec : parameter_table()) {
    if (spec.section != section || spec.key != key) continue;
    const std::string s(section), k(key);
    switch (spec.type) {
      case ParamType::boolean: return p.get_bool(s, k) != (spec.default_value == "true");
      case ParamType::choice:
      case ParamType::string: return p.get_string(s, k) != spec.default_value;
      case ParamType::integer: return p.get_int(s, k) != std::stoll(std::string(spec.default_value));
      default: return p.get_real(s, k) != std::stod(std::string(spec.default_value));
    }
  }
  return false;
}
}  // namespace

Scene Scene::from(Parameters params) {
  Scene s;
  s.params = std::move(params);
  const Parameters& p = s.params;
  const std::string& origin = p.origin();
  std::vector<std::string> errors;

  s.units = UnitSystem::from(p);
  s.constants = PhysicalConstants::from(p, s.units);
  s.dimension = static_cast<int>(p.get_int("Scene", "dimension"));
  s.boundary = p.get_string("Scene", "boundary") == "open" ? Boundary::open : Boundary::periodic;
  if (auto L = p.get_real_opt("Scene", "box_size")) {
    for (int d = 0; d < 3; ++d) s.box_size[d] = d < s.dimension ? *L : 1.0;
  }

  s.modules.hydro = p.get_bool("Scene", "hydro");
  s.modules.self_gravity = p.get_bool("Scene", "self_gravity");
  s.modules.external_potential =
      p.get_bool("ExternalPotential", "point_mass") || p.get_bool("ExternalPotential", "isothermal_sphere") ||
      p.get_bool("ExternalPotential", "nfw") || p.get_bool("ExternalPotential", "constant_acceleration");
  s.modules.conduction = s.modules.hydro && p.get_bool("SPH", "conduction");
  s.modules.time_dependent_viscosity = s.modules.hydro && p.get_bool("SPH", "time_dependent_viscosity");
  s.modules.viscosity_shock_rate =
      s.modules.time_dependent_viscosity && p.get_string("SPH", "viscosity_switch") == "shock_rate";
  s.modules.time_dependent_conduction = s.modules.conduction && p.get_bool("SPH", "time_dependent_conduction");
  s.modules.adaptive_softening =
      s.modules.hydro && s.modules.self_gravity && p.get_bool("Gravity", "adaptive_softening");

  // Leaf size: SPH's pair loops test every candidate of a leaf pair, so its leaves stay small;
  // without SPH the gravity sub-trees give the fine structure, and large leaves mean fewer
  // tasks and per-cell multipoles (tests/bench/README.md "Leaf size": the Plummer sphere and a
  // clustered box, 10^5 particles, 1.8x and 2.5x faster at 256 than at 32, as accurate).
  // Written back, so used_parameters.yml and checkpoints carry the value the run used.
  if (const auto given = p.get_real_opt("Scheduler", "cell_split_size"))
    s.cell_split_size = static_cast<int>(*given);
  else
    s.cell_split_size = s.modules.hydro ? kCellSplitSizeSph : kCellSplitSizeGravity;
  s.params.set("Scheduler", "cell_split_size", std::to_string(s.cell_split_size));

  s.time.time_begin = p.get_real("TimeIntegration", "time_begin");
  s.time.time_end = p.get_real("TimeIntegration", "time_end");
  s.time.dt_min = p.get_real("TimeIntegration", "dt_min");
  s.time.dt_max = p.get_real("TimeIntegration", "dt_max");
  s.time.global_timestep = p.get_bool("TimeIntegration", "global_timestep");

  if (!(s.time.time_end > s.time.time_begin))
    errors.push_back("TimeIntegration:time_end must be greater than TimeIntegration:time_begin");
  if (!(s.time.dt_min > 0) || !(s.time.dt_min <= s.time.dt_max))
    errors.push_back("TimeIntegration: need 0 < dt_min <= dt_max (got dt_min=" + std::to_string(s.time.dt_min) +
                     ", dt_max=" + std::to_string(s.time.dt_max) + ")");
  bool has_file = p.get_string_opt("InitialConditions", "file_name").has_value();
  bool has_generator = p.get_string("InitialConditions", "generator") != "none";
  if (!has_file && !has_generator)
    errors.push_back("InitialConditions: give file_name or a generator (one of the choices of InitialConditions:generator)");
  // Options whose feature does not exist yet refuse to run rather than change nothing.
  // TreePM's keys act in periodic boxes only: in an open one a value other than the table's
  // default would change nothing (checked by value, as used_parameters.yml gives every key).
  if (s.modules.self_gravity && s.boundary == Boundary::open)
    for (const ParamSpec& spec : parameter_table()) {
      if (spec.section != "Gravity" ||
          (spec.key != "mesh_side_length" && spec.key != "a_smooth" && spec.key != "r_cut_max" &&
           spec.key != "mesh_assignment"))
        continue;
      const std::string key(spec.key);
      if (differs_from_default(p, "Gravity", key))
        errors.push_back("Gravity:" + key + " sets the mesh of periodic self-gravity (TreePM), but Scene:boundary is "
                         "open (isolated gravity, no mesh): remove it, or set Scene:boundary: periodic");
    }
  // Adaptive softening ties the gas softening to the SPH kernel support: it needs both modules,
  // a compact softening kernel (the support is its length) and an open box (TreePM's split of
  // the softened pair is exact only for softenings below r_s, which a gas support need not be).
  if (p.get_bool("Gravity", "adaptive_softening")) {
    if (!s.modules.hydro || !s.modules.self_gravity)
      errors.push_back("Gravity:adaptive_softening: true softens the gas by its SPH kernel support: it needs "
                       "Scene:hydro and Scene:self_gravity both true");
    else if (p.get_string("Gravity", "softening") == "plummer")
      errors.push_back("Gravity:adaptive_softening: true needs a compact softening kernel (its support is the "
                       "SPH kernel support): set Gravity:softening to spline or wendland_c2, not plummer");
    else if (s.boundary == Boundary::periodic)
      errors.push_back("Gravity:adaptive_softening: true is not available in a periodic box (TreePM splits the "
                       "softened pair exactly only for softenings below r_s, which a gas kernel support need not "
                       "be): use Scene:boundary: open, or fixed softening");
  }
  // Offload: a device number or batch size that the chosen mode never uses would be ignored;
  // checked by value (used_parameters.yml and checkpoints list every key). Whether a device is
  // there is the engine's check at start (engine_offload.cpp).
  {
    const std::string mode = p.get_string("Offload", "mode");
    if ((mode == "off" || mode == "host") && p.get_int("Offload", "device") != 0)
      errors.push_back("Offload:device: " + std::to_string(p.get_int("Offload", "device")) + " names a GPU, but " +
                       "Offload:mode: " + mode + " runs on the CPU: set Offload:mode to on or auto, or remove "
                       "Offload:device");
    if (mode == "off" && differs_from_default(p, "Offload", "min_batch"))
      errors.push_back("Offload:min_batch sizes the launches of the offload loops, but Offload:mode: off runs none: "
                       "remove it, or set Offload:mode to on, auto or host");
  }
  // Artificial conduction: its coefficients are read only when it is on, and the switch's only
  // with the switch (checked by value, as the TreePM keys above).
  if (s.modules.hydro) {
    auto changed = [&](std::string_view key) { return differs_from_default(p, "SPH", key); };
    const bool conduction = p.get_bool("SPH", "conduction");
    for (const char* key : {"conduction_alpha", "time_dependent_conduction", "conduction_beta", "conduction_alpha_min"})
      if (!conduction && changed(key))
        errors.push_back(std::string("SPH:") + key + " sets the artificial conduction, but SPH:conduction is false: "
                         "remove it, or set SPH:conduction: true");
    if (conduction && !s.modules.time_dependent_conduction)
      for (const char* key : {"conduction_beta", "conduction_alpha_min"})
        if (changed(key))
          errors.push_back(std::string("SPH:") + key + " sets the time-dependent conduction, but "
                           "SPH:time_dependent_conduction is false (one coefficient, SPH:conduction_alpha): remove it, "
                           "or set SPH:time_dependent_conduction: true");
  }
  if (s.modules.hydro && !s.modules.time_dependent_viscosity && differs_from_default(p, "SPH", "viscosity_switch"))
    errors.push_back("SPH:viscosity_switch chooses how the time-dependent viscosity rises, but "
                     "SPH:time_dependent_viscosity is false (one coefficient, SPH:viscosity_alpha): remove it, or set "
                     "SPH:time_dependent_viscosity: true");
  if (!s.modules.hydro && !s.modules.gravity())
    errors.push_back("Scene: no physics is on; switch on Scene:hydro, Scene:self_gravity or an ExternalPotential");
  if (!errors.empty()) {
    std::string msg;
    for (const auto& e : errors) msg += (msg.empty() ? "" : "\n") + origin + ": " + e;
    throw InputError(msg);
  }
  return s;
}

Scene Scene::load(const std::string& file, const std::vector<std::string>& overrides) {
  return from(Parameters::from_file(file, overrides));
}

void Scene::set_box(std::array<double, 3> sides) {
  for (int d = 0; d < 3; ++d) box_size[d] = d < dimension ? sides[d] : 1.0;
  std::ostringstream os;
  os.precision(17);
  os << box_size[0];
  params.set("Scene", "box_size", os.str());
}

std::vector<std::string> Scene::module_names() const {
  std::vector<std::string> out;
  if (modules.hydro) {
    out.push_back("hydro (SPH, kernel " + params.get_string("SPH", "kernel") + ", EOS " +
                  params.get_string("SPH", "eos") + ")");
    if (modules.time_dependent_viscosity) out.push_back("time-dependent viscosity");
    if (modules.conduction)
      out.push_back(modules.time_dependent_conduction ? "artificial conduction (time-dependent)" : "artificial conduction");
  }
  if (modules.self_gravity) {
    std::string mesh;
    if (boundary == Boundary::periodic) {
      const auto n = std::to_string(params.get_int("Gravity", "mesh_side_length"));
      std::ostringstream split;
      split << params.get_real("Gravity", "a_smooth") << " cells, cut at " << params.get_real("Gravity", "r_cut_max")
            << " r_s";
      mesh = "; TreePM: mesh " + n + "^3 " + params.get_string("Gravity", "mesh_assignment") + ", r_s " + split.str();
    }
    out.push_back("self-gravity (" + params.get_string("Gravity", "solver") + ", order " +
                  std::to_string(params.get_int("Gravity", "multipole_order")) + mesh + ")");
  }
  for (const char* pot : {"point_mass", "isothermal_sphere", "nfw", "constant_acceleration"})
    if (params.get_bool("ExternalPotential", pot)) out.push_back(std::string("external potential: ") + pot);
  return out;
}

}  // namespace banyan::scene
