// The generators' registry, errors and determinism; the random numbers and the arrangements
// (lattice, glass, ball) they share.
#define BOOST_TEST_MODULE ics
#include <boost/test/unit_test.hpp>
#include <complex>
#include <set>

#include "base/error.h"
#include "ics/lattice.h"
#include "ics/random.h"
#include "ics/test_helpers.h"
#include "scene/parameters.h"

using namespace banyan;
using namespace banyan::ics;
using namespace banyan::ics::testing;
namespace tt = boost::test_tools;

namespace {

std::string error_of(const std::string& generator, const std::vector<std::string>& overrides) {
  try {
    run(generator, overrides);
  } catch (const InputError& e) {
    return e.what();
  }
  return "";
}

/// Choices of InitialConditions:generator in the parameter table, less "none".
std::set<std::string> table_generators() {
  std::set<std::string> out;
  for (const auto& p : scene::parameter_table())
    if (p.section == "InitialConditions" && p.key == "generator") {
      std::string_view c = p.choices;
      while (!c.empty()) {
        const auto bar = c.find('|');
        const std::string name(c.substr(0, bar));
        if (name != "none") out.insert(name);
        if (bar == std::string_view::npos) break;
        c.remove_prefix(bar + 1);
      }
    }
  return out;
}

/// A dimension each generator supports, and the overrides giving it a small, fast run.
std::vector<std::string> small_run(const std::string& g) {
  if (g == "sod") return {"Scene:dimension:1", "InitialConditions:n:64"};
  if (g == "gresho" || g == "kelvin_helmholtz") return {"Scene:dimension:2", "InitialConditions:n:16"};
  if (g == "sedov" || g == "noh" || g == "uniform" || g == "jeans") return {"InitialConditions:n:8"};
  return {"InitialConditions:n:500"};
}

}  // namespace

BOOST_AUTO_TEST_CASE(registry_matches_the_parameter_table) {
  std::set<std::string> names;
  for (const auto& g : generators()) {
    names.insert(std::string(g.name));
    BOOST_TEST(!g.dimensions.empty());
    // The help says what n means (or that it is ignored).
    BOOST_TEST((g.help.find("n = ") != std::string_view::npos ||
                g.help.find("n is ignored") != std::string_view::npos),
               g.name);
  }
  BOOST_TEST(names == table_generators());
}

BOOST_AUTO_TEST_CASE(unknown_generator_is_an_input_error) {
  particles::Particles p = particles::Particles::for_modules({});
  BOOST_CHECK_THROW(generate("sodd", params_for("sod"), p), InputError);
}

BOOST_AUTO_TEST_CASE(unsupported_dimension_names_generator_and_dimensions) {
  auto msg = error_of("sod", {"Scene:dimension:2"});
  BOOST_TEST(msg.find("sod") != std::string::npos, msg);
  BOOST_TEST(msg.find("1 or 3") != std::string::npos, msg);
  msg = error_of("gresho", {"Scene:dimension:3"});
  BOOST_TEST(msg.find("gresho supports Scene:dimension 2") != std::string::npos, msg);
  for (const std::string g : {"sedov", "noh", "evrard", "plummer", "boss_bodenheimer", "kepler"}) {
    msg = error_of(g, {"Scene:dimension:2"});
    BOOST_TEST(msg.find(g + " supports Scene:dimension 3") != std::string::npos, msg);
  }
  msg = error_of("kelvin_helmholtz", {"Scene:dimension:1"});
  BOOST_TEST(msg.find("kelvin_helmholtz supports Scene:dimension 2") != std::string::npos, msg);
}

BOOST_AUTO_TEST_CASE(bad_resolution_and_box_are_input_errors) {
  auto msg = error_of("sod", {"Scene:dimension:1", "InitialConditions:n:60"});
  BOOST_TEST(msg.find("multiple of 8") != std::string::npos, msg);
  BOOST_TEST(msg.find("try 64") != std::string::npos, msg);
  msg = error_of("kelvin_helmholtz", {"Scene:dimension:2", "InitialConditions:n:30"});
  BOOST_TEST(msg.find("multiple of 4") != std::string::npos, msg);
  msg = error_of("sedov", {"InitialConditions:n:8", "Scene:box_size:2"});
  BOOST_TEST(msg.find("Scene:box_size") != std::string::npos, msg);
  msg = error_of("sod", {"InitialConditions:n:32", "Scene:box_size:2"});
  BOOST_TEST(msg.find("remove Scene:box_size") != std::string::npos, msg);
  msg = error_of("evrard", {"InitialConditions:n:100", "Scene:box_size:1.5"});
  BOOST_TEST(msg.find("too small") != std::string::npos, msg);
  msg = error_of("sedov", {"InitialConditions:n:3", "InitialConditions:lattice:glass"});
  BOOST_TEST(msg.find("at least 4") != std::string::npos, msg);
  msg = error_of("sedov", {"InitialConditions:n:100000"});
  BOOST_TEST(msg.find("too many particles") != std::string::npos, msg);
  msg = error_of("uniform", {"Scene:dimension:1", "InitialConditions:lattice:glass"});
  BOOST_TEST(msg.find("lattice") != std::string::npos, msg);
}

BOOST_AUTO_TEST_CASE(every_generator_is_deterministic_for_a_seed) {
  // Same seed: identical bytes in every field. A different seed changes the random ones.
  const std::set<std::string> random_ones{"plummer", "evrard", "uniform", "sedov"};
  for (const auto& g : generators()) {
    const std::string name(g.name);
    auto overrides = small_run(name);
    if (name == "evrard" || name == "uniform" || name == "sedov")
      overrides.push_back("InitialConditions:lattice:glass");
    const auto a = run(name, overrides), b = run(name, overrides);
    overrides.push_back("InitialConditions:seed:2");
    const auto c = run(name, overrides);
    for (int s = 0; s < particles::kSpeciesCount; ++s) {
      BOOST_TEST(identical(a.particles.species[s], b.particles.species[s]), name);
      if (random_ones.count(name) && a.particles.species[s].size() > 0)
        BOOST_TEST(!identical(a.particles.species[s], c.particles.species[s]), name);
    }
  }
}

BOOST_AUTO_TEST_CASE(only_fields_the_store_has_are_written) {
  // Without hydro the gas store has no smoothing length or internal energy; nothing breaks and
  // the gas problems still fill positions, velocities, masses and IDs.
  for (const auto& g : generators()) {
    const std::string name(g.name);
    const auto out = run(name, small_run(name), /*hydro=*/false);
    const auto& s = out.particles.total() == out.gas().size() ? out.gas() : out.particles.collisionless();
    BOOST_TEST(!s.has(Field::smoothing_length));
    BOOST_TEST(s.size() > 0u, name);
    BOOST_TEST(total_mass(s) > 0, name);
  }
}

BOOST_AUTO_TEST_CASE(rng_uniform_and_directions) {
  // Uniform deviates in [0,1) with mean 1/2; unit vectors of norm 1 and mean 0. Tolerances: 5
  // standard errors of the mean, sqrt(1/12 / N) and sqrt(1/3 / N) per component, N = 10^5.
  Rng rng(42);
  constexpr int n = 100000;
  double sum = 0, lo = 1, hi = 0;
  for (int i = 0; i < n; ++i) {
    const double u = rng.uniform();
    sum += u, lo = std::min(lo, u), hi = std::max(hi, u);
  }
  BOOST_TEST(lo >= 0.0);
  BOOST_TEST(hi < 1.0);
  BOOST_TEST(std::abs(sum / n - 0.5) < 5 * std::sqrt(1.0 / 12 / n));
  Vec3 mean{0, 0, 0};
  double worst = 0;
  for (int i = 0; i < n; ++i) {
    const Vec3 e = rng.unit_vector();
    worst = std::max(worst, std::abs(norm(e) - 1));
    for (int d = 0; d < 3; ++d) mean[d] += e[d] / n;
  }
  BOOST_TEST(worst < 1e-15);
  for (int d = 0; d < 3; ++d) BOOST_TEST(std::abs(mean[d]) < 5 * std::sqrt(1.0 / 3 / n));
  // The same seed gives the same stream; sub-stream seeds differ from each other and the seed.
  Rng a(7), b(7);
  for (int i = 0; i < 100; ++i) BOOST_TEST(a.uniform() == b.uniform());
  BOOST_TEST(substream_seed(1, 0) != substream_seed(1, 1));
  BOOST_TEST(substream_seed(1, 1) != substream_seed(2, 0));
}

BOOST_AUTO_TEST_CASE(cubic_lattice_cell_centres) {
  const auto p = cubic_lattice(2, {2, 1, 1}, {4, 2, 7});
  BOOST_TEST_REQUIRE(p.size() == 8u);
  BOOST_TEST(p[0][0] == 0.25);
  BOOST_TEST(p[0][1] == 0.25);
  BOOST_TEST(p[0][2] == 0.0);
  BOOST_TEST(p[7][0] == 1.75);
  BOOST_TEST(p[7][1] == 0.75);
}

BOOST_AUTO_TEST_CASE(glass_is_disordered_and_evenly_spaced) {
  // A glass has no memory of the lattice (structure factor S(k) = |sum e^{ik.x}|^2 / N at the
  // lattice's wave vector k = 2 pi n / L: N for the lattice, O(1) for a disordered set; we ask
  // < 20), suppressed density fluctuations at the box scale (S(2 pi/L) < 0.1, Poisson has 1), and
  // no close pairs (nearest neighbours beyond 0.6 mean spacings; measured 0.75, Poisson ~0.05).
  for (int dim : {2, 3}) {
    const std::int64_t k = dim == 2 ? 40 : 12;
    const Counts counts{k, k, dim == 3 ? k : 1};
    const auto p = block(Arrangement::glass, dim, {1, 1, 1}, counts, 3);
    const double n = static_cast<double>(p.size()), delta = 1.0 / static_cast<double>(k);
    for (int d = 0; d < dim; ++d) {
      std::complex<double> s_lattice = 0, s_box = 0;
      for (const Vec3& x : p) {
        s_lattice += std::polar(1.0, 2 * M_PI * static_cast<double>(k) * x[d]);
        s_box += std::polar(1.0, 2 * M_PI * x[d]);
      }
      BOOST_TEST_MESSAGE("glass " << dim << "D axis " << d << ": S(lattice) " << std::norm(s_lattice) / n
                                  << ", S(box) " << std::norm(s_box) / n);
      BOOST_TEST(std::norm(s_lattice) / n < 20.0);
      BOOST_TEST(std::norm(s_box) / n < 0.1);
    }
    double closest = 1e300;
    for (std::size_t i = 0; i < p.size(); ++i)
      for (std::size_t j = i + 1; j < p.size(); ++j) {
        double r2 = 0;
        for (int d = 0; d < dim; ++d) {
          double dx = p[i][d] - p[j][d];
          dx -= std::round(dx);
          r2 += dx * dx;
        }
        closest = std::min(closest, r2);
      }
    BOOST_TEST_MESSAGE("glass " << dim << "D: closest pair " << std::sqrt(closest) / delta << " spacings");
    BOOST_TEST(std::sqrt(closest) > 0.6 * delta);
    for (const Vec3& x : p)
      for (int d = 0; d < 3; ++d) BOOST_TEST_REQUIRE((d < dim ? x[d] >= 0 && x[d] < 1 : x[d] == 0));
  }
}

BOOST_AUTO_TEST_CASE(ball_fractions_are_ranks_and_directions_unit) {
  for (Arrangement a : {Arrangement::cubic, Arrangement::glass, Arrangement::random}) {
    const auto b = ball(a, 1000, 5);
    BOOST_TEST_REQUIRE(b.size() == 1000u);
    double worst = 0;
    for (std::size_t i = 0; i < b.size(); ++i) {
      worst = std::max(worst, std::abs(norm(b[i].direction) - 1));
      BOOST_TEST_REQUIRE((b[i].mass_fraction > 0 && b[i].mass_fraction <= 1));
      if (a != Arrangement::random && i > 0) BOOST_TEST_REQUIRE(b[i].mass_fraction >= b[i - 1].mass_fraction);
    }
    // Lattice and glass: the points of equal fraction (one shell, of equal radius) [first, last)
    // share the fraction (first + last) / (2n), their mean rank + 1/2 over n.
    if (a != Arrangement::random)
      for (std::size_t first = 0; first < b.size();) {
        std::size_t last = first + 1;
        while (last < b.size() && b[last].mass_fraction == b[first].mass_fraction) ++last;
        BOOST_TEST_REQUIRE(b[first].mass_fraction == 0.5 * static_cast<double>(first + last) / 1000,
                           tt::tolerance(1e-15));
        if (a == Arrangement::glass) BOOST_TEST_REQUIRE(last == first + 1);  // a glass has no shells
        first = last;
      }
    BOOST_TEST(worst < 1e-14);
  }
}
