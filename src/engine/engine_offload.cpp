// Where the interaction loops run (Offload:mode, device, min_batch): the CPU back ends, the
// OpenMP target loops of offload/ on a device, or those loops on the host. Decided once, at
// the start of a run, on each rank from what its OpenMP runtime sees.
#include <string>

#include "base/error.h"
#include "engine/engine.h"
#include "gravity/gravity_tree.h"
#include "offload/kernels.h"

namespace banyan::engine {

namespace {

/// The interactions of this scene that have an offload form: SPH density and force; the tree
/// walk's P2P and M2P where GravitySettings::offload_gap() finds no form missing.
struct OffloadForms {
  bool sph = false, gravity = false;
  std::string cpu_only;  ///< what stays on the CPU and why, for run.log
};

OffloadForms offload_forms(const scene::Scene& s) {
  OffloadForms f;
  f.sph = s.modules.hydro;
  if (s.modules.self_gravity) {
    f.cpu_only = gravity::GravitySettings::from(s).offload_gap();
    f.gravity = f.cpu_only.empty();
  }
  return f;
}

}  // namespace

void Engine::configure_offload() {
  const auto& p = scene_.params;
  const std::string mode = p.get_string("Offload", "mode");
  offload::Runtime r;
  r.device = static_cast<int>(p.get_int("Offload", "device"));
  r.min_batch = static_cast<std::size_t>(p.get_int("Offload", "min_batch"));
  const int devices = offload::device_count();
  const std::string where = "rank " + std::to_string(rank_) + " (build offload targets " +
                            offload::build_targets() + ", " + std::to_string(devices) + " device(s) seen)";
  const OffloadForms forms = offload_forms(scene_);
  if (mode == "on") {
    if (devices == 0)
      throw InputError("Offload:mode: on, but " + where +
                       " has no GPU to run on (build with -DBANYAN_OFFLOAD=nvptx on a GPU node, or set Offload:mode "
                       "to auto or off)");
    if (r.device >= devices)
      throw InputError("Offload:device: " + std::to_string(r.device) + " is not a device of " + where +
                       " (numbers 0 to " + std::to_string(devices - 1) + ")");
    if (!forms.sph && !forms.gravity)
      throw InputError("Offload:mode: on, but no interaction of this scene has an offload form: " + forms.cpu_only +
                       "; set Offload:mode to auto or off");
    r.placement = offload::Placement::device;
  } else if (mode == "auto") {
    r.placement = devices > r.device ? offload::Placement::device : offload::Placement::cpu;
  } else if (mode == "host") {
    if (!forms.sph && !forms.gravity)
      throw InputError("Offload:mode: host, but no interaction of this scene has an offload form: " + forms.cpu_only);
    r.placement = offload::Placement::host;
  }
  if (r.placement != offload::Placement::cpu && !forms.sph && !forms.gravity) r.placement = offload::Placement::cpu;
  offload::configure(r);
  const bool sph = r.placement != offload::Placement::cpu && forms.sph,
             grav = r.placement != offload::Placement::cpu && forms.gravity;
  if (r.placement == offload::Placement::cpu)
    offload_line_ = "  offload: off (" +
                    (mode == "off" ? std::string("Offload:mode: off")
                                   : "Offload:mode: auto, " + std::to_string(devices) + " device(s) seen") +
                    "): every interaction on the CPU back ends" +
                    (mode == "auto" && devices > r.device && !forms.cpu_only.empty()
                         ? " (no offload form for this scene: " + forms.cpu_only + ")"
                         : std::string());
  else
    offload_line_ = "  offload: " + offload::placement_name() + " runs" + (sph ? " SPH density, force" : "") +
                    (sph && grav ? "," : "") + (grav ? " gravity P2P, M2P" : "") +
                    " in batches of at least " + std::to_string(r.min_batch) + " targets" +
                    (forms.cpu_only.empty() ? "" : "; on the CPU: " + forms.cpu_only);
}

}  // namespace banyan::engine
