// What the test programs run under mpirun share (tests/mpi, tests/pio): the ranks of
// MPI_COMM_WORLD, particle fixtures, and a Boost.Test main that initialises MPI, lets rank 0
// report (the others log into a buffer shown only when they fail) and fails every rank when one
// fails. Include it after defining BOOST_TEST_MODULE and BOOST_TEST_NO_MAIN; a program calls
// run_tests() from its main().
#pragma once

#include <mpi.h>

#include <algorithm>
#include <array>
#include <bit>
#include <boost/test/unit_test.hpp>
#include <cstring>
#include <iostream>
#include <sstream>
#include <string>
#include <vector>

#include "ics/generators.h"
#include "particles/particle_store.h"
#include "scene/scene.h"

namespace banyan::testing::mpi_test {

inline MPI_Comm world() { return MPI_COMM_WORLD; }
inline int my_rank() {
  int r = 0;
  MPI_Comm_rank(world(), &r);
  return r;
}
inline int ranks() {
  int s = 1;
  MPI_Comm_size(world(), &s);
  return s;
}
/// True on every rank when `ok` is true on every rank.
inline bool everywhere(bool ok) {
  int mine = ok, all = 0;
  MPI_Allreduce(&mine, &all, 1, MPI_INT, MPI_LAND, world());
  return all;
}
inline std::int64_t sum_over_ranks(std::int64_t v) {
  std::int64_t out = 0;
  MPI_Allreduce(&v, &out, 1, MPI_INT64_T, MPI_SUM, world());
  return out;
}
/// A line of the test's own report, from rank 0.
inline void say(const std::string& text) {
  if (my_rank() == 0) std::cout << "  [np " << ranks() << "] " << text << std::endl;
}

inline std::uint64_t mix(std::uint64_t x) {  // splitmix64
  x += 0x9e3779b97f4a7c15ULL;
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ULL;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebULL;
  return x ^ (x >> 31);
}

/// Every module on, so that the particle stores carry every field.
inline scene::ModuleSet all_modules() {
  scene::ModuleSet m;
  m.hydro = m.self_gravity = m.time_dependent_viscosity = true;
  return m;
}

/// The particles of a generator with every field (overrides: Section:key:value).
inline particles::Particles generate(const std::string& generator, const std::vector<std::string>& overrides) {
  const std::string yaml =
      "Scene:\n  hydro: true\n  self_gravity: true\nPhysicalConstants:\n  G: 1\nTimeIntegration:\n"
      "  time_end: 1\nInitialConditions:\n  generator: " +
      generator + "\n";
  const auto params = scene::Parameters::from_string(yaml, "test.yml", overrides);
  auto p = particles::Particles::for_modules(all_modules());
  ics::generate(generator, params, p);
  return p;
}

inline const std::uint64_t* ids(const particles::ParticleStore& s) {
  return s.data<std::uint64_t>(particles::Field::particle_ids);
}
inline std::array<double, 3> position(const particles::ParticleStore& s, std::size_t i) {
  using particles::Field;
  return {s.data<double>(Field::coordinates, 0)[i], s.data<double>(Field::coordinates, 1)[i],
          s.data<double>(Field::coordinates, 2)[i]};
}

/// Every field the generators leave at zero gets bytes drawn from the particle's ID (doubles
/// finite), so that the comparisons see every byte of every field move and land in its row.
inline void fill_other_fields(particles::ParticleStore& s) {
  using particles::Field;
  static const Field generated[] = {Field::coordinates,  Field::velocities,       Field::masses,
                                    Field::particle_ids, Field::smoothing_length, Field::internal_energy};
  for (Field f : s.fields()) {
    if (std::find(std::begin(generated), std::end(generated), f) != std::end(generated)) continue;
    const auto& info = particles::info(f);
    const std::size_t elem = particles::size_of(info.type);
    for (int c = 0; c < info.components; ++c)
      for (std::size_t i = 0; i < s.size(); ++i) {
        std::uint64_t bits = mix(ids(s)[i] * 131 + static_cast<unsigned>(f) * 7 + c);
        if (info.type == particles::DataType::f64)
          bits = std::bit_cast<std::uint64_t>(double(bits >> 11) * 0x1p-40);
        if (info.type == particles::DataType::f32)
          bits = std::bit_cast<std::uint32_t>(float(bits >> 40) * 0x1p-12f);
        std::memcpy(s.bytes(f).data() + (c * s.size() + i) * elem, &bits, elem);
      }
  }
}

/// Ranks other than 0 log into this buffer, printed only when they fail.
inline std::ostringstream& rank_log() {
  static std::ostringstream log;
  return log;
}
struct QuietOtherRanks {
  QuietOtherRanks() {
    if (my_rank() != 0) boost::unit_test::unit_test_log.set_stream(rank_log());
  }
};
BOOST_TEST_GLOBAL_CONFIGURATION(QuietOtherRanks);

/// The program's main: MPI, the tests on every rank, the worst result of all ranks.
inline int run_tests(int argc, char* argv[], const char* program) {
  int provided = 0;
  MPI_Init_thread(&argc, &argv, MPI_THREAD_FUNNELED, &provided);
  std::vector<std::string> args(argv, argv + argc);
  if (my_rank() != 0) {
    std::erase_if(args, [](const std::string& a) {
      return a.rfind("--log_level", 0) == 0 || a.rfind("--report_level", 0) == 0;
    });
    args.push_back("--log_level=error");
    args.push_back("--report_level=no");
  }
  std::vector<char*> cargs;
  for (auto& a : args) cargs.push_back(a.data());
  cargs.push_back(nullptr);
  const int result = boost::unit_test::unit_test_main(&init_unit_test, int(args.size()), cargs.data());
  // A failure on any rank fails every rank.
  int worst = 0;
  MPI_Allreduce(&result, &worst, 1, MPI_INT, MPI_MAX, world());
  if (my_rank() != 0 && result != 0)
    std::cerr << program << ", rank " << my_rank() << " of " << ranks() << ":\n" << rank_log().str() << std::flush;
  if (my_rank() == 0 && worst != result) std::cerr << program << ": failures on other ranks\n";
  MPI_Finalize();
  return worst;
}

}  // namespace banyan::testing::mpi_test
