#include <iostream>
#include <sstream>

#include "app/commands/commands.h"
#include "app/commands/options.h"
#include "ics/generators.h"
#include "io/snapshot.h"
#include "scene/parameters.h"

namespace banyan::app {

namespace {
std::string ic_help() {
  std::ostringstream os;
  os << "usage: banyan ic PROBLEM [--n N] [--seed S] [--dimension D] [--lattice cubic|glass|random]\n"
        "                         [-P InitialConditions:key:value ...] -o FILE.hdf5\n"
        "  Writes initial conditions of a standard problem in the SWIFT/GADGET HDF5 layout.\n"
        "  Problem options are the keys of the InitialConditions section (banyan params).\n\nproblems:\n";
  for (const auto& g : ics::generators())
    os << "  " << g.name << std::string(g.name.size() < 18 ? 18 - g.name.size() : 1, ' ') << "(dimension "
       << g.dimensions << ") " << g.help << "\n";
  return os.str();
}
}  // namespace

int command_ic(const std::vector<std::string>& args) {
  OptionReader opt(args, "ic");
  std::string problem, out;
  std::vector<std::string> overrides;
  while (!opt.done()) {
    auto a = opt.next();
    if (a == "--help" || a == "-h") {
      std::cout << ic_help();
      return 0;
    } else if (a == "-o" || a == "--output") {
      out = opt.value(a);
    } else if (a == "--n") {
      overrides.push_back("InitialConditions:n:" + opt.value(a));
    } else if (a == "--seed") {
      overrides.push_back("InitialConditions:seed:" + opt.value(a));
    } else if (a == "--lattice") {
      overrides.push_back("InitialConditions:lattice:" + opt.value(a));
    } else if (a == "--dimension") {
      overrides.push_back("Scene:dimension:" + opt.value(a));
    } else if (a == "-P") {
      overrides.push_back(opt.value(a));
    } else if (!a.empty() && a[0] == '-') {
      opt.unknown(a);
    } else if (problem.empty()) {
      problem = a;
    } else {
      throw InputError("banyan ic: more than one problem given");
    }
  }
  if (problem.empty()) throw InputError("banyan ic: no problem given\n" + ic_help());
  if (out.empty()) throw InputError("banyan ic: no output file given (-o FILE.hdf5)");
  const std::string yaml = "TimeIntegration:\n  time_end: 1\n";
  overrides.insert(overrides.begin(), "InitialConditions:generator:" + problem);
  auto params = scene::Parameters::from_string(yaml, "banyan ic", overrides);
  scene::ModuleSet modules;
  modules.hydro = true;
  modules.self_gravity = true;
  auto particles = particles::Particles::for_modules(modules);
  const auto box = ics::generate(problem, params, particles);
  io::write_initial_conditions(out, particles, box.box_size, box.dimension);
  std::cout << "wrote " << out << ": " << particles.gas().size() << " gas, " << particles.collisionless().size()
            << " collisionless particles, dimension " << box.dimension << ", box " << box.box_size[0] << " x "
            << box.box_size[1] << " x " << box.box_size[2] << "\n";
  return 0;
}

}  // namespace banyan::app
