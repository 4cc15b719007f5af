#include <exception>
#include <iostream>

#include "app/commands/commands.h"
#include "base/error.h"
#include "base/mpi.h"
#include "build_info.h"
#include "offload/kernels.h"
#include "simd/kernels.h"

namespace banyan::app {

std::string version_text() {
  std::string s = "banyan " BANYAN_VERSION " (git " BANYAN_GIT_HASH ")\n";
  s += "compiler: " BANYAN_COMPILER ", build " BANYAN_BUILD_TYPE ", flags:" BANYAN_CXX_FLAGS "\n";
  s += "SIMD targets:";
  for (const auto& t : simd::compiled_targets()) s += " " + t;
  s += " (dispatch picks " + simd::dispatched_target() + ")\n";
  s += "offload: build targets " + offload::build_targets() + ", " + std::to_string(offload::device_count()) +
       " device(s) seen (Offload:mode auto " +
       (offload::device_count() > 0 ? std::string("runs the offload/ loops on device 0") : std::string("keeps runs on the CPU")) +
       ")\n";
  s += "MPI: ";
  s += mpi::active() ? std::to_string(mpi::size()) + " rank(s), thread level " + mpi::thread_level()
                     : std::string("not started (run under mpirun or srun for ranks)");
  s += "\n";
  return s;
}

namespace {
const char* kUsage =
    "usage: banyan COMMAND [options]\n"
    "\n"
    "commands:\n"
    "  run SCENE.yml     run a scene (banyan run --help)\n"
    "  ic PROBLEM        write initial conditions of a standard problem (banyan ic --help)\n"
    "  check SCENE.yml   validate a scene and its initial conditions, print its summary\n"
    "  params            print the parameter reference (--markdown for a table)\n"
    "  tradeoff SCENE.yml  run a scene over a grid of settings against a reference: cost and errors\n"
    "                    of each (banyan tradeoff --help)\n"
    "  partition SCENE.yml --ranks N,...  METIS domain decomposition of the top-level cells over\n"
    "                    MPI ranks: cut, balance, bytes per rank (banyan partition --help)\n"
    "\n"
    "  --help, --version\n"
    "exit codes: 0 success, 1 internal error, 2 bad input, 3 numerical failure\n";
}  // namespace

int main_dispatch(int argc, char** argv) {
  std::vector<std::string> args(argv + 1, argv + argc);
  if (args.empty()) {
    std::cerr << kUsage;
    return static_cast<int>(ExitCode::bad_input);
  }
  const std::string cmd = args.front();
  std::vector<std::string> rest(args.begin() + 1, args.end());
  return mpi::run_agreed(cmd, [&]() -> int {
    if (cmd == "--help" || cmd == "-h" || cmd == "help") {
      if (mpi::rank() == 0) std::cout << kUsage;
      return 0;
    }
    if (cmd == "--version") {
      if (mpi::rank() == 0) std::cout << version_text();
      return 0;
    }
    // Only a run has work to share between ranks; the other commands would each do it N times.
    if (mpi::size() > 1 && cmd != "run")
      throw InputError("started on " + std::to_string(mpi::size()) +
                       " MPI ranks: this command runs on one process; start it without mpirun");
    if (cmd == "run") return command_run(rest);
    if (cmd == "ic") return command_ic(rest);
    if (cmd == "check") return command_check(rest);
    if (cmd == "params") return command_params(rest);
    if (cmd == "tradeoff") return command_tradeoff(rest);
    if (cmd == "partition") return command_partition(rest);
    std::cerr << "banyan: unknown command '" << cmd << "'\n" << kUsage;
    return static_cast<int>(ExitCode::bad_input);
  });
}

}  // namespace banyan::app
