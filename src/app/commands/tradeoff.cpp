// banyan tradeoff: the sweep's pieces that run nothing (the knobs, the grid of settings, error
// statistics, the Pareto front); tradeoff_command.cpp runs the settings, tradeoff_outputs.cpp
// reads what they wrote.
#include "app/commands/tradeoff.h"

#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include "app/commands/tradeoff_outputs.h"
#include "base/error.h"
#include "scene/parameters.h"
#include "scene/scene.h"
#include "simd/kernels.h"

namespace banyan::app {
namespace tradeoff {

namespace fs = std::filesystem;


Knob parse_knob(const std::string& text, const std::string& option) {
  const auto eq = text.find('=');
  const auto colon = text.find(':');
  if (eq == std::string::npos || colon == std::string::npos || colon > eq)
    throw InputError(option + " " + text + ": expected Section:key=value" +
                     (option == "--vary" ? "1,value2,..." : ""));
  Knob k;
  k.section = text.substr(0, colon);
  k.key = text.substr(colon + 1, eq - colon - 1);
  bool known = false;
  std::vector<std::string> all;
  for (const auto& p : scene::parameter_table()) {
    known = known || (p.section == k.section && p.key == k.key);
    all.push_back(std::string(p.section) + ":" + std::string(p.key));
  }
  if (!known) {
    std::string msg = option + " " + text + ": unknown parameter " + k.name();
    if (auto s = scene::did_you_mean(k.name(), all)) msg += " (did you mean '" + *s + "'?)";
    throw InputError(msg + "; banyan params lists them");
  }
  k.values = split(text.substr(eq + 1), ',');
  for (const auto& v : k.values)
    if (v.empty()) throw InputError(option + " " + text + ": an empty value for " + k.name());
  if (option == "--reference" && k.values.size() != 1)
    throw InputError("--reference " + text + ": one value for " + k.name() + " (the reference is one run)");
  return k;
}

void validate_knob(const Knob& knob, const std::string& option, const std::string& scene_file,
                   const std::vector<std::string>& overrides) {
  for (const auto& v : knob.values) {
    auto with = overrides;
    with.push_back(knob.name() + ":" + v);
    const std::string where = option + " " + knob.name() + "=" + v + ": ";
    try {
      scene::Scene::load(scene_file, with);
    } catch (const InputError& e) {
      // The parameter layer names the value as the override it was given as: "-P S:k:v: ...".
      std::string what = e.what();
      const std::string as_override = "-P " + with.back() + ": ";
      if (what.rfind(as_override, 0) == 0) what = what.substr(as_override.size());
      throw InputError(where + what);
    }
    if (knob.name() == "Scheduler:simd") {
      // The run would refuse it when its engine starts; say so now. Selecting a target here
      // is harmless (this process computes nothing) and is undone.
      try {
        simd::select_target(v);
        simd::select_target("auto");
      } catch (const std::invalid_argument& e) {
        simd::select_target("auto");
        throw InputError(where + "Scheduler:simd: " + e.what());
      }
    }
  }
}

std::vector<Setting> grid(const std::vector<Knob>& knobs) {
  std::vector<Setting> out{Setting{}};
  for (const auto& k : knobs) {
    std::vector<Setting> next;
    for (const auto& s : out)
      for (const auto& v : k.values) {
        auto t = s;
        t.emplace_back(k.name(), v);
        next.push_back(std::move(t));
      }
    out = std::move(next);
  }
  return out;
}

Spread spread(std::vector<double> values) {
  if (values.empty()) return {kNaN, kNaN, kNaN};
  std::sort(values.begin(), values.end());
  auto rank = [&](double q) {
    return values[static_cast<std::size_t>(std::ceil(q * double(values.size()))) - 1];
  };
  return {rank(0.5), rank(0.99), values.back()};
}

std::vector<std::size_t> pareto_front(const std::vector<double>& cost, const std::vector<double>& error) {
  std::vector<std::size_t> out;
  for (std::size_t i = 0; i < cost.size(); ++i) {
    if (!std::isfinite(cost[i]) || !std::isfinite(error[i])) continue;
    bool dominated = false;
    for (std::size_t j = 0; j < cost.size() && !dominated; ++j) {
      if (j == i || !std::isfinite(cost[j]) || !std::isfinite(error[j])) continue;
      dominated = cost[j] <= cost[i] && error[j] <= error[i] && (cost[j] < cost[i] || error[j] < error[i]);
    }
    if (!dominated) out.push_back(i);
  }
  return out;
}

}  // namespace tradeoff
}  // namespace banyan::app
