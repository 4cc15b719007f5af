// The generators' registry (name, dimensions, help), their options, the checks they share, and
// the copy of a problem's particles into the store's fields.
#include "ics/generators.h"

#include <array>
#include <cmath>
#include <sstream>

#include "base/error.h"
#include "ics/problems.h"

namespace banyan::ics {
namespace {

// clang-format off
constexpr std::array<GeneratorInfo, 11> kGenerators{{
  {"sod", "1|3",
   "Sod (1978) shock tube in a periodic box [0,2) along x with two interfaces (x=0 and x=1): "
   "rho=1, P=1 in [0,1); rho=0.125, P=0.1 in [1,2); v=0; u=P/((gamma-1) rho), gamma = "
   "InitialConditions:gamma (Sod: 1.4). Equal-mass particles. n = particles along x in the dense "
   "half, a multiple of 8. 1D: n + n/8 particles, spacings 1/n and 8/n. 3D: tube 2 x 0.25 x 0.25, "
   "lattice spacing 1/n (dense) and 2/n (light), n^3/16 + n^3/128 particles, no Scene:box_size; "
   "lattice cubic|glass."},
  {"sedov", "3",
   "Sedov-Taylor blast: periodic unit box, rho=1, u=background_u, plus the energy "
   "InitialConditions:energy shared by the particles within 2 mean spacings of the centre with "
   "cubic-spline weights. n = particles per dimension (n^3); lattice cubic|glass."},
  {"noh", "3",
   "Noh (1987) implosion: periodic box of side 2 (as SWIFT's Noh_3D), rho=1, v = -r_hat (unit "
   "speed towards the centre) everywhere, u=background_u. The faces, where the flows part, "
   "disturb only gas that started there: judge r < 1 - t. n = particles per dimension (n^3); "
   "lattice cubic|glass."},
  {"gresho", "2",
   "Gresho & Chan (1990) vortex: periodic unit box, rho=1, v_phi = 5r (r<0.2), 2-5r (r<0.4), 0; "
   "P = 5+12.5r^2, 9+12.5r^2-20r+4ln(5r), 3+4ln2 about (0.5,0.5); u=P/((gamma-1) rho), gamma = "
   "InitialConditions:gamma (5/3). n = particles per dimension (n^2); lattice cubic|glass."},
  {"kelvin_helmholtz", "2",
   "McNally, Lyra & Passy (2012) Kelvin-Helmholtz test: periodic unit box, rho=1, v_x=+0.5 for "
   "|y-1/2|>1/4 and rho=2, v_x=-0.5 inside, interfaces smoothed over L=0.025, v_y=0.01 sin(4 pi x), "
   "P=2.5, u=P/((gamma-1) rho) (gamma 5/3). Equal-mass particles: square lattice of spacing 1/n "
   "outside, centred square lattice (spacing 1/(n sqrt2)) in the dense stripe, stretched in y "
   "onto the smoothed density. n = particles along x in the rho=1 stripes, a multiple of 4: "
   "1.5 n^2 particles; lattice cubic|glass."},
  {"evrard", "3",
   "Evrard (1988) collapse: sphere M=R=1 of density M/(2 pi R^2 r), u=0.05 GM/R (G: PhysicalConstants:G "
   "or the one InternalUnitSystem implies when the scene sets either, else 1), at rest, centred "
   "in a box of side 10 R (or Scene:box_size). n = particles in total. lattice cubic (or glass): "
   "a cubic lattice (glass) ball stretched radially onto M(<r) = M (r/R)^2; random: radii "
   "R sqrt(X), X uniform, isotropic directions."},
  {"plummer", "3",
   "Plummer (1911) sphere, G=M=a=1 (G: the scene's, see evrard), positions and velocities by "
   "Aarseth, Henon & Wielen (1974) with mass fractions below 0.999 (radii < 38.7 a), centre of "
   "mass and bulk velocity removed, centred in a box of side 160 a (or Scene:box_size). "
   "n = particles in total. Collisionless particles; gas (u=background_u) when Scene:hydro is on."},
  {"boss_bodenheimer", "3",
   "Burkert & Bodenheimer (1993), Bate & Burkert (1997) cloud: uniform sphere M=1 Msun, "
   "R=5e16 cm (rho0 = 3.80e-18 g/cm^3), solid rotation Omega=7.2e-13 /s about z, density "
   "rho0 (1 + 0.1 cos 2phi) by shifting the equal-mass particles in phi, u = c_s^2/(gamma-1) "
   "(gamma = InitialConditions:gamma) "
   "(c_s = SPH:isothermal_sound_speed when given, else 1.66e4 cm/s), all in the internal units; "
   "centred in a box of side 10 R. n = particles in total; lattice cubic|glass (a ball as for "
   "evrard) or random."},
  {"uniform", "1|2|3",
   "Uniform gas at rest: periodic box of side Scene:box_size (default 1), rho=1, u=background_u. "
   "n = particles per dimension (n^dim); lattice cubic, glass (2D, 3D) or random."},
  {"jeans", "3",
   "Jeans (1902) instability: periodic cube of side Scene:box_size (default 1), rho = 1 + A cos(2 pi x/L) "
   "(A = InitialConditions:amplitude) by shifting a cubic lattice along x, x = x0 - A L/(2 pi) "
   "sin(2 pi x0/L), at rest, u = c_s^2/(gamma-1) (c_s = SPH:isothermal_sound_speed, default 1; "
   "gamma = InitialConditions:gamma). Linear theory (self-gravity on): omega^2 = c_s^2 k^2 - 4 pi G rho, "
   "k = 2 pi/L. n = particles per dimension (n^3); lattice cubic|glass."},
  {"kepler", "3",
   "Two point masses m1=m2=0.5 (G=M=1; G: the scene's, see evrard), semi-major axis 1, eccentricity "
   "InitialConditions:eccentricity, at apocentre on the x axis moving along y, centre of mass at "
   "rest at the centre of a box of side 10. n is ignored (2 particles). Collisionless particles; "
   "gas (u=background_u) when Scene:hydro is on."},
}};
// clang-format on

const GeneratorInfo* find_generator(std::string_view name) {
  for (const auto& g : kGenerators)
    if (g.name == name) return &g;
  return nullptr;
}

std::string in_quotes(std::string_view s) { return "'" + std::string(s) + "'"; }

bool supports_dimension(const GeneratorInfo& g, int dim) {
  const std::string d = std::to_string(dim);
  std::string_view list = g.dimensions;
  while (!list.empty()) {
    const auto bar = list.find('|');
    if (list.substr(0, bar) == d) return true;
    if (bar == std::string_view::npos) break;
    list.remove_prefix(bar + 1);
  }
  return false;
}

std::string format(double x) {
  std::ostringstream os;
  os.precision(10);
  os << x;
  return os.str();
}

void write_particles(const ParticleSet& s, particles::ParticleStore& store) {
  using particles::Field;
  const std::size_t n = s.size();
  store.resize(n);
  if (store.has(Field::coordinates))
    for (int c = 0; c < 3; ++c) {
      double* p = store.data<double>(Field::coordinates, c);
      for (std::size_t i = 0; i < n; ++i) p[i] = s.x[i][c];
    }
  if (store.has(Field::velocities))
    for (int c = 0; c < 3; ++c) {
      double* p = store.data<double>(Field::velocities, c);
      for (std::size_t i = 0; i < n; ++i) p[i] = s.v[i][c];
    }
  if (store.has(Field::masses)) {
    double* p = store.data<double>(Field::masses);
    for (std::size_t i = 0; i < n; ++i) p[i] = s.m[i];
  }
  if (store.has(Field::particle_ids)) {
    std::uint64_t* p = store.data<std::uint64_t>(Field::particle_ids);
    for (std::size_t i = 0; i < n; ++i) p[i] = i + 1;
  }
  if (store.has(Field::smoothing_length)) {
    double* p = store.data<double>(Field::smoothing_length);
    for (std::size_t i = 0; i < n; ++i) p[i] = s.h[i];
  }
  if (store.has(Field::internal_energy)) {
    double* p = store.data<double>(Field::internal_energy);
    for (std::size_t i = 0; i < n; ++i) p[i] = s.u[i];
  }
}

}  // namespace

std::span<const GeneratorInfo> generators() { return kGenerators; }

Options Options::from(std::string_view problem, const scene::Parameters& p) {
  Options o;
  o.problem = std::string(problem);
  o.n = p.get_int("InitialConditions", "n");
  o.seed = static_cast<std::uint64_t>(p.get_int("InitialConditions", "seed"));
  const std::string lattice = p.get_string("InitialConditions", "lattice");
  if (lattice == "cubic")
    o.lattice = Arrangement::cubic;
  else if (lattice == "glass")
    o.lattice = Arrangement::glass;
  else if (lattice == "random")
    o.lattice = Arrangement::random;
  else
    throw InputError("InitialConditions:lattice " + in_quotes(lattice) + " is not cubic, glass or random");
  o.gamma = p.get_real("InitialConditions", "gamma");
  o.energy = p.get_real("InitialConditions", "energy");
  o.background_u = p.get_real("InitialConditions", "background_u");
  o.eccentricity = p.get_real("InitialConditions", "eccentricity");
  o.amplitude = p.get_real("InitialConditions", "amplitude");
  o.dimension = static_cast<int>(p.get_int("Scene", "dimension"));
  o.hydro = p.get_bool("Scene", "hydro");
  o.box_size = p.get_real_opt("Scene", "box_size");
  o.eta = p.get_real("SPH", "resolution_eta");
  if (p.given("SPH", "isothermal_sound_speed"))
    o.isothermal_sound_speed = p.get_real("SPH", "isothermal_sound_speed");
  o.units = scene::UnitSystem::from(p);
  // The gravitating problems are posed with G = 1. A scene that fixes G (PhysicalConstants:G, or
  // its InternalUnitSystem, from which G follows) gets velocities and energies for its G; one that
  // sets neither (banyan ic, whose cgs default would give G = 6.7e-8) gets G = 1.
  bool units_given = false;
  for (const char* key : {"UnitMass_in_cgs", "UnitLength_in_cgs", "UnitVelocity_in_cgs"})
    units_given = units_given || p.given("InternalUnitSystem", key);
  o.G = p.given("PhysicalConstants", "G") || units_given ? scene::PhysicalConstants::from(p, o.units).G : 1.0;
  return o;
}

void ParticleSet::reserve(std::size_t n) {
  x.reserve(n), v.reserve(n), m.reserve(n), u.reserve(n), h.reserve(n);
}

void ParticleSet::add(const Vec3& pos, const Vec3& vel, double mass, double energy, double smoothing) {
  x.push_back(pos), v.push_back(vel), m.push_back(mass), u.push_back(energy), h.push_back(smoothing);
}

void require_lattice(const Options& o, std::initializer_list<Arrangement> allowed) {
  std::string names;
  for (Arrangement a : allowed) {
    if (a == o.lattice) return;
    names += (names.empty() ? "" : ", ") + std::string(name_of(a));
  }
  throw InputError("InitialConditions:generator " + o.problem + " in " + std::to_string(o.dimension) +
                   "D takes InitialConditions:lattice " + names + " (got " + std::string(name_of(o.lattice)) +
                   ")");
}

void require_multiple(const Options& o, std::int64_t value, std::int64_t divisor, std::string_view what) {
  if (value > 0 && value % divisor == 0) return;
  const std::int64_t up = value <= 0 ? divisor : (value / divisor + 1) * divisor;
  throw InputError("InitialConditions:n of generator " + o.problem + " counts " + std::string(what) +
                   " and must be a positive multiple of " + std::to_string(divisor) + " (got " +
                   std::to_string(value) + "; try " + std::to_string(up) + ")");
}

void require_fixed_box(const Options& o, double side) {
  if (!o.box_size || std::abs(*o.box_size - side) <= 1e-12 * side) return;
  throw InputError("Scene:box_size " + format(*o.box_size) + " does not fit generator " + o.problem +
                   ", whose box has side " + format(side) + " along x: remove Scene:box_size or set it to " +
                   format(side));
}

double isolated_box_side(const Options& o, double radius, double default_side) {
  if (!o.box_size) return default_side;
  if (*o.box_size < 2 * radius)
    throw InputError("Scene:box_size " + format(*o.box_size) + " is too small for generator " + o.problem +
                     ": the object has radius " + format(radius) + ", the box needs a side of at least " +
                     format(2 * radius));
  return *o.box_size;
}

std::int64_t lattice_total(const Options& o, std::int64_t per_dim, int dim) {
  constexpr double kMaxParticles = 1e11;  // far beyond any memory; keeps counts in 64 bits
  if (per_dim < 1 || std::pow(static_cast<double>(per_dim), dim) > kMaxParticles)
    throw InputError("InitialConditions:n = " + std::to_string(per_dim) +
                     " per dimension gives too many particles for generator " + o.problem +
                     " (at most 1e11)");
  std::int64_t total = 1;
  for (int d = 0; d < dim; ++d) total *= per_dim;
  return total;
}

double smoothing_guess(const Options& o, double mass, double density, int dim) {
  return o.eta * std::pow(mass / density, 1.0 / dim);
}

Problem make_problem(std::string_view problem, const Options& o) {
  const GeneratorInfo* g = find_generator(problem);
  if (!g) {
    std::string names;
    for (const auto& k : kGenerators) names += (names.empty() ? "" : ", ") + std::string(k.name);
    throw InputError("unknown generator " + in_quotes(problem) + " (InitialConditions:generator is one of " +
                     names + ")");
  }
  if (!supports_dimension(*g, o.dimension)) {
    // "1|2|3" -> "1, 2 or 3"
    std::string dims(g->dimensions);
    const auto last = dims.rfind('|');
    if (last != std::string::npos) dims.replace(last, 1, " or ");
    for (std::size_t bar; (bar = dims.find('|')) != std::string::npos;) dims.replace(bar, 1, ", ");
    throw InputError("InitialConditions:generator " + std::string(g->name) + " supports Scene:dimension " +
                     dims + " (got " + std::to_string(o.dimension) + ")");
  }
  if (problem == "sod") return make_sod(o);
  if (problem == "sedov") return make_sedov(o);
  if (problem == "noh") return make_noh(o);
  if (problem == "gresho") return make_gresho(o);
  if (problem == "kelvin_helmholtz") return make_kelvin_helmholtz(o);
  if (problem == "evrard") return make_evrard(o);
  if (problem == "plummer") return make_plummer(o);
  if (problem == "boss_bodenheimer") return make_boss_bodenheimer(o);
  if (problem == "uniform") return make_uniform(o);
  if (problem == "jeans") return make_jeans(o);
  return make_kepler(o);
}

GeneratedBox generate(std::string_view problem, const scene::Parameters& params,
                      particles::Particles& particles) {
  const Options o = Options::from(problem, params);
  Problem p = make_problem(problem, o);
  // The generator defines every particle of the run: the other species is emptied.
  const int target = static_cast<int>(p.species);
  particles.species[1 - target].resize(0);
  write_particles(p.particles, particles.species[target]);
  return p.box;
}

}  // namespace banyan::ics
