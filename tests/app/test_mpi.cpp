// The banyan program under mpirun: every rank ends with the same exit code, the message is
// printed once (naming the rank that found it), and nothing hangs (each command runs under
// `timeout`, so a hang fails the test instead of blocking the suite).
#define BOOST_TEST_MODULE mpi
#include <boost/test/unit_test.hpp>

#include <fstream>

#include "support/test_support.h"

using namespace banyan::testing;
namespace fs = std::filesystem;

namespace {

// mpirun as root needs Open MPI's two variables; --oversubscribe for more ranks than cores.
std::string mpirun(int ranks, const std::string& args, int& status) {
  std::string out;
  const std::string cmd = "OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 timeout 120 " +
                          std::string(BANYAN_MPIEXEC) + " --oversubscribe -np " + std::to_string(ranks) + " " +
                          banyan_exe() + " " + args;
  status = run_command(cmd, &out);
  return out;
}

std::size_t count(const std::string& text, const std::string& what) {
  std::size_t n = 0;
  for (auto at = text.find(what); at != std::string::npos; at = text.find(what, at + what.size())) ++n;
  return n;
}

}  // namespace

BOOST_AUTO_TEST_CASE(one_rank_under_mpirun_runs_as_without_it) {
  auto dir = scratch_dir("mpi_one_rank");
  int st;
  auto out = mpirun(1, "run " + source_path("inputs/sedov_3d.yml").string() +
                           " -P InitialConditions:n:8 -P TimeIntegration:time_end:0.001 --quiet --output " +
                           (dir / "out").string(),
                    st);
  BOOST_TEST(st == 0, out);
  BOOST_TEST(fs::exists(dir / "out" / "snapshot_0000.hdf5"));
  out = mpirun(2, "--version", st);
  BOOST_TEST(st == 0, out);
  BOOST_TEST(count(out, "MPI: 2 rank(s)") == 1, out);
}

BOOST_AUTO_TEST_CASE(many_ranks_are_refused_once_with_exit_2_until_the_decomposition_exists) {
  auto dir = scratch_dir("mpi_refused");
  for (int ranks : {2, 3}) {
    int st;
    auto out = mpirun(ranks, "run " + source_path("inputs/sedov_3d.yml").string() +
                                 " -P InitialConditions:n:8 --output " + (dir / "out").string(),
                      st);
    BOOST_TEST(st == 2, out);
    BOOST_TEST(count(out, "a run on several MPI ranks is not implemented yet") == 1, out);
    BOOST_TEST(!fs::exists(dir / "out" / "snapshot_0000.hdf5"));
  }
  int st;
  auto out = mpirun(2, "ic sedov -o " + (dir / "ics.hdf5").string(), st);
  BOOST_TEST(st == 2, out);
  BOOST_TEST(count(out, "runs on one process") == 1, out);
}

BOOST_AUTO_TEST_CASE(bad_input_on_two_ranks_exits_2_with_one_message) {
  auto dir = scratch_dir("mpi_bad_input");
  int st;
  // A missing scene file.
  auto out = mpirun(2, "run " + (dir / "missing.yml").string(), st);
  BOOST_TEST(st == 2, out);
  BOOST_TEST(count(out, "missing.yml") == 1, out);
  BOOST_TEST(count(out, "(rank 0 of 2)") == 1, out);
  // A malformed scene: the key and the line named once.
  std::ofstream(dir / "bad.yml") << "Scene:\n  hydro: true\nTimeIntegration:\n  time_end: 1\n"
                                    "InitialConditions:\n  generator: uniform\nSPH:\n  CFL_conditon: 0.1\n";
  out = mpirun(2, "run " + (dir / "bad.yml").string(), st);
  BOOST_TEST(st == 2, out);
  BOOST_TEST(count(out, "SPH:CFL_conditon") == 1, out);
  // A missing initial-conditions file.
  out = mpirun(2, "run " + source_path("inputs/sedov_3d.yml").string() + " -P InitialConditions:file_name:" +
                      (dir / "no_ics.hdf5").string() + " --output " + (dir / "out").string(),
               st);
  BOOST_TEST(st == 2, out);
  BOOST_TEST(count(out, "no_ics.hdf5") == 1, out);
}
