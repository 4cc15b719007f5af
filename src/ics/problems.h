// Internal interface of the generators: the options every problem reads, the particles a problem
// produces (array of structures, copied into the store's fields at the end), and one function
// per problem (one file each: sod.cpp, sedov.cpp, ...). generators.cpp dispatches by name.
#pragma once

#include <cstdint>
#include <initializer_list>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "ics/generators.h"
#include "ics/lattice.h"
#include "particles/fields.h"
#include "scene/parameters.h"
#include "scene/units.h"

namespace banyan::ics {

/// The generator's inputs, read once from the parameters (InitialConditions, Scene, SPH,
/// InternalUnitSystem and PhysicalConstants sections).
struct Options {
  std::string problem;
  std::int64_t n = 1000;                         ///< InitialConditions:n (meaning per problem)
  std::uint64_t seed = 1;                        ///< InitialConditions:seed
  Arrangement lattice = Arrangement::cubic;      ///< InitialConditions:lattice
  double gamma = 5.0 / 3.0;                      ///< InitialConditions:gamma
  double energy = 1;                             ///< InitialConditions:energy
  double background_u = 1e-6;                    ///< InitialConditions:background_u
  double eccentricity = 0.5;                     ///< InitialConditions:eccentricity
  double amplitude = 0.01;                       ///< InitialConditions:amplitude
  int dimension = 3;                             ///< Scene:dimension
  bool hydro = false;                            ///< Scene:hydro
  std::optional<double> box_size;                ///< Scene:box_size when the scene gives it
  double eta = 1.2348;                           ///< SPH:resolution_eta
  std::optional<double> isothermal_sound_speed;  ///< SPH:isothermal_sound_speed when given
  scene::UnitSystem units;
  /// Newton's constant in internal units when the scene fixes it (PhysicalConstants:G or an
  /// InternalUnitSystem key given), else 1: the gravitating problems are posed with G = 1.
  double G = 1;

  static Options from(std::string_view problem, const scene::Parameters& params);
};

/// Particles as a problem makes them; unused coordinates (2D: z, 1D: y and z) are 0.
struct ParticleSet {
  std::vector<Vec3> x, v;
  std::vector<double> m, u, h;
  std::size_t size() const { return x.size(); }
  void reserve(std::size_t n);
  void add(const Vec3& pos, const Vec3& vel, double mass, double energy, double smoothing);
};

/// A problem's result: the particles, the box, and the species they belong to.
struct Problem {
  ParticleSet particles;
  GeneratedBox box;
  particles::Species species = particles::Species::gas;
};

// One function per generator (names as in InitialConditions:generator).
Problem make_sod(const Options& o);
Problem make_sedov(const Options& o);
Problem make_noh(const Options& o);
Problem make_gresho(const Options& o);
Problem make_kelvin_helmholtz(const Options& o);
Problem make_evrard(const Options& o);
Problem make_plummer(const Options& o);
Problem make_boss_bodenheimer(const Options& o);
Problem make_uniform(const Options& o);
Problem make_jeans(const Options& o);
Problem make_kepler(const Options& o);

/// Runs generator `problem` (InputError if unknown or its dimension is unsupported).
Problem make_problem(std::string_view problem, const Options& o);

// Checks shared by the problems; each throws InputError naming the generator.
/// `o.lattice` must be one of `allowed`.
void require_lattice(const Options& o, std::initializer_list<Arrangement> allowed);
/// `value` must be a positive multiple of `divisor` (what = what n counts).
void require_multiple(const Options& o, std::int64_t value, std::int64_t divisor, std::string_view what);
/// A problem with its own fixed box: Scene:box_size, when given, must equal its x side.
void require_fixed_box(const Options& o, double side);
/// An isolated object of outer radius `radius`: the box is Scene:box_size when given (at least
/// 2 radius) or `default_side`; returns the side.
double isolated_box_side(const Options& o, double radius, double default_side);
/// n^dim particles, refusing totals a 64-bit count or the memory could not hold.
std::int64_t lattice_total(const Options& o, std::int64_t per_dim, int dim);

/// Smoothing-length first guess: eta times the mean spacing (m/rho)^(1/dim).
double smoothing_guess(const Options& o, double mass, double density, int dim);

}  // namespace banyan::ics
