// The one table of scene parameters. Adding a key here is all it takes for the scene parser,
// used_parameters.yml, snapshots' /Parameters and `banyan params --markdown` to know it.
#include <array>

#include "scene/parameters.h"

namespace banyan::scene {
namespace {

using T = ParamType;
constexpr double kHuge = 1e308;

// clang-format off
constexpr ParamSpec kTable[] = {
  // --- InternalUnitSystem (SWIFT names) ---
  // Defaults: GADGET's units (1e10 Msun, 1 kpc, 1 km/s; Springel 2005), which yt's GADGET-HDF5
  // reader assumes.
  {"InternalUnitSystem", "UnitMass_in_cgs", T::real, "1.98840987e43", false, 1e-300, kHuge, {}, "Internal mass unit in grams (default 1e10 Msun)"},
  {"InternalUnitSystem", "UnitLength_in_cgs", T::real, "3.0856775814913673e21", false, 1e-300, kHuge, {}, "Internal length unit in centimetres (default 1 kpc)"},
  {"InternalUnitSystem", "UnitVelocity_in_cgs", T::real, "1e5", false, 1e-300, kHuge, {}, "Internal velocity unit in cm/s (default 1 km/s; time unit = length/velocity)"},
  {"InternalUnitSystem", "UnitCurrent_in_cgs", T::real, "1", false, 1e-300, kHuge, {}, "Internal current unit in amperes"},
  {"InternalUnitSystem", "UnitTemp_in_cgs", T::real, "1", false, 1e-300, kHuge, {}, "Internal temperature unit in kelvin"},

  // --- PhysicalConstants ---
  {"PhysicalConstants", "G", T::real, "", false, 0, kHuge, {}, "Newton's constant in internal units; derived from CODATA 2018 and the unit system when absent"},

  // --- TimeIntegration ---
  {"TimeIntegration", "time_begin", T::real, "0", false, -kHuge, kHuge, {}, "Start time (internal units)"},
  {"TimeIntegration", "time_end", T::real, "", true, -kHuge, kHuge, {}, "End time (internal units), > time_begin"},
  {"TimeIntegration", "dt_min", T::real, "1e-10", false, 0, kHuge, {}, "Smallest time-step allowed; a particle needing less stops the run (exit 3)"},
  {"TimeIntegration", "dt_max", T::real, "1e-2", false, 0, kHuge, {}, "Largest time-step allowed"},
  {"TimeIntegration", "global_timestep", T::boolean, "false", false, 0, 0, {}, "All particles on the smallest time bin (no individual time-steps)"},

  // --- Snapshots ---
  {"Snapshots", "basename", T::string, "snapshot", false, 0, 0, {}, "Snapshot file prefix: BASENAME_NNNN.hdf5"},
  {"Snapshots", "time_first", T::real, "0", false, -kHuge, kHuge, {}, "Time of the first regular snapshot after the initial one"},
  {"Snapshots", "delta_time", T::real, "0.1", false, 1e-300, kHuge, {}, "Time between snapshots"},
  {"Snapshots", "xdmf", T::boolean, "true", false, 0, 0, {}, "Write an XDMF sidecar next to each snapshot (ParaView, VisIt)"},
  {"Snapshots", "units", T::choice, "gadget", false, 0, 0, "gadget|internal", "Units of the snapshot datasets: GADGET's (1e10 Msun, kpc, km/s: what yt.load assumes for GADGET-HDF5) or the internal units; /Units says which"},

  // --- Statistics ---
  {"Statistics", "delta_time", T::real, "1e-2", false, 1e-300, kHuge, {}, "Time between rows of statistics.csv"},

  // --- InitialConditions ---
  {"InitialConditions", "file_name", T::string, "", false, 0, 0, {}, "HDF5 initial conditions in the SWIFT/GADGET layout (replaces the generator)"},
  {"InitialConditions", "generator", T::choice, "none", false, 0, 0,
   "none|sod|sedov|noh|gresho|kelvin_helmholtz|evrard|plummer|boss_bodenheimer|uniform|jeans|kepler",
   "Built-in initial conditions (banyan ic PROBLEM)"},
  {"InitialConditions", "n", T::integer, "32", false, 1, 1e12, {}, "Resolution: particles in total (evrard, plummer, boss_bodenheimer), or per dimension for the lattice generators (see banyan ic --help)"},
  {"InitialConditions", "seed", T::integer, "1", false, 0, 4294967295.0, {}, "Random seed of the generator (deterministic for a given seed)"},
  {"InitialConditions", "lattice", T::choice, "cubic", false, 0, 0, "cubic|glass|random", "Particle arrangement: cubic lattice, glass (relaxed jittered lattice) or random (Monte-Carlo; evrard, boss_bodenheimer, uniform)"},
  {"InitialConditions", "gamma", T::real, "1.6666666666666667", false, 1.0000001, 10, {}, "Adiabatic index used to set internal energies from pressures"},
  {"InitialConditions", "energy", T::real, "1", false, 0, kHuge, {}, "Blast energy (sedov)"},
  {"InitialConditions", "background_u", T::real, "1e-6", false, 0, kHuge, {}, "Specific internal energy of cold backgrounds (sedov, noh, uniform; plummer and kepler when they are gas)"},
  {"InitialConditions", "amplitude", T::real, "0.01", false, 0, 0.5, {}, "Relative density amplitude of the sinusoidal perturbation (jeans)"},
  {"InitialConditions", "eccentricity", T::real, "0.5", false, 0, 0.999, {}, "Orbital eccentricity (kepler)"},
  {"InitialConditions", "cleanup_h_factor", T::real, "1", false, 0, kHuge, {}, "Factor applied to smoothing lengths read from the file"},

  // --- Scene ---
  {"Scene", "dimension", T::integer, "3", false, 1, 3, {}, "Number of spatial dimensions"},
  {"Scene", "boundary", T::choice, "periodic", false, 0, 0, "periodic|open", "Box boundary: periodic, or open (vacuum) where the domain follows the particles; periodic self-gravity is TreePM (a cube)"},
  {"Scene", "box_size", T::real, "", false, 1e-300, kHuge, {}, "Box side length; taken from the IC file's BoxSize or the generator when absent"},
  {"Scene", "hydro", T::boolean, "false", false, 0, 0, {}, "Smoothed particle hydrodynamics on (gas particles)"},
  {"Scene", "self_gravity", T::boolean, "false", false, 0, 0, {}, "Self-gravity on (all particles)"},
  {"Scene", "accuracy", T::choice, "default", false, 0, 0, "fast|default|accurate", "Preset of the accuracy knobs (opening angle, multipole order, Courant factor, ...; see the presets table below): the scene's own keys win"},

  // --- SPH ---
  {"SPH", "kernel", T::choice, "cubic_spline", false, 0, 0, "cubic_spline|quintic_spline|wendland_c2|wendland_c4|wendland_c6", "Smoothing kernel (Dehnen & Aly 2012)"},
  {"SPH", "resolution_eta", T::real, "1.2348", false, 0.1, 10, {}, "Target smoothing length in units of the mean inter-particle separation"},
  {"SPH", "h_tolerance", T::real, "1e-4", false, 1e-12, 0.1, {}, "Relative tolerance of the smoothing-length iteration"},
  {"SPH", "h_newton_accept", T::real, "1e-3", false, 0, 0.01, {}, "Newton steps of the smoothing-length iteration up to this relative size are taken with the density moved to first order, without another neighbour pass (0: off)"},
  {"SPH", "h_min_ratio", T::real, "0", false, 0, 1, {}, "Smallest smoothing length in units of the gravitational softening (0: no limit)"},
  {"SPH", "h_max", T::real, "", false, 1e-300, kHuge, {}, "Largest smoothing length (default: a quarter of the box)"},
  {"SPH", "max_ghost_iterations", T::integer, "30", false, 1, 1000, {}, "Newton-Raphson iterations before a particle's smoothing length counts as not converged"},
  {"SPH", "CFL_condition", T::real, "0.1", false, 1e-6, 1, {}, "Courant factor of the signal-velocity time-step"},
  {"SPH", "eos", T::choice, "ideal", false, 0, 0, "ideal|isothermal|polytropic|barotropic", "Equation of state"},
  {"SPH", "gamma", T::real, "1.6666666666666667", false, 1.0000001, 10, {}, "Adiabatic index (ideal, polytropic, barotropic stiff part)"},
  {"SPH", "isothermal_sound_speed", T::real, "1", false, 0, kHuge, {}, "Sound speed of the isothermal EOS and of the barotropic EOS below the critical density"},
  {"SPH", "polytropic_constant", T::real, "1", false, 0, kHuge, {}, "K in P = K rho^gamma (polytropic EOS)"},
  {"SPH", "barotropic_critical_density", T::real, "1e-14", false, 0, kHuge, {}, "Density above which the barotropic EOS stiffens (internal units)"},
  {"SPH", "viscosity_alpha", T::real, "0.8", false, 0, 10, {}, "Artificial viscosity coefficient (initial value when time-dependent)"},
  {"SPH", "viscosity_alpha_min", T::real, "0.1", false, 0, 10, {}, "Floor of the time-dependent viscosity"},
  {"SPH", "viscosity_alpha_max", T::real, "2", false, 0, 10, {}, "Ceiling of the time-dependent viscosity"},
  {"SPH", "viscosity_beta", T::real, "3", false, 0, 100, {}, "Quadratic (von Neumann-Richtmyer) viscosity coefficient relative to alpha (Monaghan 1997)"},
  {"SPH", "viscosity_length", T::real, "0.1", false, 1e-6, 10, {}, "Decay length of the time-dependent viscosity in smoothing lengths"},
  {"SPH", "time_dependent_viscosity", T::boolean, "true", false, 0, 0, {}, "Morris & Monaghan (1997) time-dependent viscosity"},
  {"SPH", "viscosity_switch", T::choice, "morris_monaghan", false, 0, 0, "morris_monaghan|shock_rate", "How the time-dependent viscosity rises: morris_monaghan (a source max(-div v, 0) (alpha_max - alpha), Morris & Monaghan 1997) or shock_rate (Cullen & Dehnen 2010 as SPHENIX writes it, Borrow et al. 2022: alpha set at once to alpha_max S / (c^2 + S), S = H^2 max(-d(div v)/dt, 0) where the flow converges); either decays over h / (SPH:viscosity_length c), to alpha_min or to that target"},
  {"SPH", "balsara_switch", T::boolean, "true", false, 0, 0, {}, "Balsara (1995) switch against shear viscosity"},
  {"SPH", "conduction", T::boolean, "false", false, 0, 0, {}, "Artificial conduction (Price 2008)"},
  {"SPH", "conduction_alpha", T::real, "1", false, 0, 10, {}, "Artificial conduction coefficient: with SPH:time_dependent_conduction the ceiling alpha_D,max of each particle's coefficient, else the one value of every pair"},
  {"SPH", "time_dependent_conduction", T::boolean, "false", false, 0, 0, {}, "SPHENIX's conduction switch (Borrow et al. 2022): each particle's alpha_D, from 0, is raised by the Laplacian of u (beta H laplace(u) / sqrt(u)), decays to SPH:conduction_alpha_min on the kernel's signal-crossing time, and is capped by conduction_alpha (1 - the neighbours' largest alpha times Balsara switch / viscosity_alpha_max, with time-dependent viscosity) so that it is off in shocks; a pair takes the pressure-weighted mean and v_D = sqrt(|dP| / rho) + |v.r|/r. false: Price (2008) with conduction_alpha for every pair"},
  {"SPH", "conduction_beta", T::real, "1", false, 0, 100, {}, "Source strength beta of the time-dependent conduction (SWIFT's diffusion_beta)"},
  {"SPH", "conduction_alpha_min", T::real, "0", false, 0, 10, {}, "Floor of the time-dependent conduction coefficient, which it decays to"},
  {"SPH", "minimal_internal_energy", T::real, "0", false, 0, kHuge, {}, "Floor of the specific internal energy"},
  {"SPH", "timestep_limiter", T::boolean, "true", false, 0, 0, {}, "Saitoh & Makino (2009) limiter: neighbours' time bins within a factor of 4"},

  // --- Gravity ---
  {"Gravity", "solver", T::choice, "tree", false, 0, 0, "tree|direct", "Tree of multipoles, or direct O(N^2) summation"},
  {"Gravity", "opening", T::choice, "geometric", false, 0, 0, "geometric|adaptive", "Cell opening criterion"},
  {"Gravity", "theta", T::real, "0.5", false, 0, 2, {}, "Opening angle of the geometric criterion"},
  {"Gravity", "max_relative_error", T::real, "1e-3", false, 1e-10, 1, {}, "Target relative force error of the adaptive criterion"},
  {"Gravity", "multipole_order", T::integer, "2", false, 1, 4, {}, "Multipole order: 1 monopole, 2 quadrupole, 3 octupole, 4 hexadecapole"},
  {"Gravity", "softening", T::choice, "wendland_c2", false, 0, 0, "plummer|spline|wendland_c2", "Softening kernel"},
  {"Gravity", "softening_length", T::real, "0.01", false, 0, kHuge, {}, "Plummer-equivalent softening length"},
  {"Gravity", "adaptive_softening", T::boolean, "false", false, 0, 0, {}, "Gas softened by its SPH kernel support (Gravity:softening's kernel), with the correction terms of Price & Monaghan (2007); collisionless particles keep Gravity:softening_length"},
  {"Gravity", "mesh_side_length", T::integer, "64", false, 8, 1024, {}, "Periodic boxes (TreePM): mesh points per side of the long-range particle mesh"},
  {"Gravity", "a_smooth", T::real, "1.25", false, 0.1, 10, {}, "Periodic boxes (TreePM): split scale r_s in mesh cells (r_s = a_smooth L / mesh_side_length)"},
  {"Gravity", "r_cut_max", T::real, "6", false, 1, 20, {}, "Periodic boxes (TreePM): the tree's short-range force is cut beyond r_cut_max r_s"},
  {"Gravity", "mesh_assignment", T::choice, "tsc", false, 0, 0, "cic|tsc", "Periodic boxes (TreePM): mass assignment and interpolation (cloud-in-cell or triangular-shaped cloud)"},
  {"Gravity", "eta", T::real, "0.025", false, 1e-9, 10, {}, "Time-step factor of the acceleration criterion dt = sqrt(2 eta softening / |a|)"},

  // --- ExternalPotential ---
  {"ExternalPotential", "point_mass", T::boolean, "false", false, 0, 0, {}, "Point-mass potential on"},
  {"ExternalPotential", "point_mass_mass", T::real, "1", false, 0, kHuge, {}, "Mass of the point mass"},
  {"ExternalPotential", "isothermal_sphere", T::boolean, "false", false, 0, 0, {}, "Singular isothermal sphere potential on"},
  {"ExternalPotential", "isothermal_sphere_velocity", T::real, "1", false, 0, kHuge, {}, "Circular velocity of the isothermal sphere"},
  {"ExternalPotential", "nfw", T::boolean, "false", false, 0, 0, {}, "NFW halo potential on"},
  {"ExternalPotential", "nfw_mass", T::real, "1", false, 0, kHuge, {}, "Characteristic mass 4 pi rho_s r_s^3 of the NFW halo"},
  {"ExternalPotential", "nfw_scale_radius", T::real, "1", false, 1e-300, kHuge, {}, "Scale radius r_s of the NFW halo"},
  {"ExternalPotential", "constant_acceleration", T::boolean, "false", false, 0, 0, {}, "Uniform acceleration on"},
  {"ExternalPotential", "acceleration_x", T::real, "0", false, -kHuge, kHuge, {}, "x component of the uniform acceleration"},
  {"ExternalPotential", "acceleration_y", T::real, "0", false, -kHuge, kHuge, {}, "y component of the uniform acceleration"},
  {"ExternalPotential", "acceleration_z", T::real, "0", false, -kHuge, kHuge, {}, "z component of the uniform acceleration"},
  {"ExternalPotential", "centre_x", T::real, "0", false, -kHuge, kHuge, {}, "x of the potential's centre"},
  {"ExternalPotential", "centre_y", T::real, "0", false, -kHuge, kHuge, {}, "y of the potential's centre"},
  {"ExternalPotential", "centre_z", T::real, "0", false, -kHuge, kHuge, {}, "z of the potential's centre"},
  {"ExternalPotential", "softening", T::real, "0", false, 0, kHuge, {}, "Plummer softening of the central cusp"},
  {"ExternalPotential", "timestep_mult", T::real, "0.03", false, 1e-9, 10, {}, "Time-step factor: dt <= timestep_mult * sqrt(r / |a|) (the local dynamical time)"},

  // --- Scheduler ---
  // 32, not SWIFT's 400: Banyan's pair loops are not sorted along the pair axis, so smaller leaves
  // waste fewer distance checks (Sedov 24^3 to t=0.02, one thread: 10.8 s at 400, 4.8 s at 100,
  // 3.6 s at 50, 3.1 s at 32, 2.9 s at 20 with ~2x the tasks).
  {"Scheduler", "cell_split_size", T::integer, "", false, 1, 1e9, {}, "Largest number of particles in a leaf cell (default: 32 with SPH, whose pair loops test every candidate of a leaf; 256 without, where the gravity sub-trees give the fine structure: fewer tasks and multipoles, as accurate)"},
  {"Scheduler", "deterministic", T::boolean, "false", false, 0, 0, {}, "Bitwise identical results whatever the number of threads"},
  {"Scheduler", "drift_all", T::boolean, "false", false, 0, 0, {}, "Drift every leaf each step (as GADGET; SWIFT's --drift-all), not only those the step's tasks read"},
  {"Scheduler", "repartition_threshold", T::real, "0.05", false, 0, kHuge, {}, "Several MPI ranks: partition the top cells again, weighted by their measured task time, after a step that updated at least 95 % of the particles and whose task time per rank differs by more than this fraction of the mean ((max - min) / mean, SWIFT's DomainDecomposition:trigger); 0: never"},
  {"Scheduler", "dump_tasks", T::integer, "0", false, 0, 1e9, {}, "Write tasks_STEP.csv every N steps (0: never)"},
  {"Scheduler", "simd", T::string, "auto", false, 0, 0, {}, "SIMD target of the interaction kernels: auto, scalar, or a Highway target name"},
  {"Scheduler", "precision", T::choice, "mixed", false, 0, 0, "mixed|double", "Arithmetic of the SIMD gravity P2P and M2P loops: mixed (float on values made dimensionless per target group: coordinates relative to it in units of its extent, or of the accepted multipoles' largest size for M2P, masses and moments in their scales; summed per group, added in double) or double; TreePM's short-range M2P is double in both; the SPH loops follow Scheduler:sph_precision"},
  {"Scheduler", "sph_precision", T::choice, "mixed", false, 0, 0, "mixed|double", "Arithmetic of the SIMD SPH density and force loops: mixed (float lanes on values made dimensionless per task: positions relative to the targets in units of their support, velocities relative to a target in units of the largest speed or sound speed, masses, densities and pressures in their scales; sums added in double; SWIFT's float loops, and the tradeoff tool finds the same errors as double, README) or double"},
  {"Scheduler", "check_finite", T::boolean, "false", false, 0, 0, {}, "Stop at the first non-finite value (exit 3) naming particle, field, step and task"},

  // --- Offload ---
  {"Offload", "mode", T::choice, "auto", false, 0, 0, "auto|on|off|host", "Where the SPH density and force loops and the gravity walk's P2P and M2P run: auto (the OpenMP target loops of offload/ on a GPU when this build has offload targets and the OpenMP runtime sees a device, else the CPU back ends), on (on the device; exit 2 when there is none), off (the CPU back ends: simd/ or scalar), host (the OpenMP target loops on the CPU threads: the offload path checked without a device). The offload loops are double whatever Scheduler:precision / sph_precision say (those choose the SIMD loops' arithmetic); forms they lack (TreePM short range, adaptive softening, the direct sum, the ghost's smoothing-length iterations, the limiter) stay on the CPU"},
  {"Offload", "device", T::integer, "0", false, 0, 1024, {}, "OpenMP device number the loops run on (mode on or auto); must be below the number of devices the runtime sees"},
  {"Offload", "min_batch", T::integer, "32", false, 1, 1e9, {}, "Fewest targets (active particles of a cell task or a gravity leaf) a launch takes: smaller batches stay on the CPU back ends (a launch costs ~10 us on a GPU)"},

  // --- Restarts ---
  {"Restarts", "enable", T::boolean, "true", false, 0, 0, {}, "Write checkpoints"},
  {"Restarts", "delta_hours", T::real, "1", false, 1e-9, kHuge, {}, "Wall-clock hours between checkpoints"},
  {"Restarts", "max_run_hours", T::real, "0", false, 0, kHuge, {}, "Write a checkpoint and stop cleanly after this many wall-clock hours (0: no limit)"},
  {"Restarts", "subdir", T::string, "checkpoint", false, 0, 0, {}, "Checkpoint folder inside the output folder"},
};

// Scene:accuracy presets: the values a scene gets for the keys it leaves out (keys it gives
// win). "default" is the table above. Chosen from the curves `banyan tradeoff` measured
// (README.md, "Speed against accuracy"; tests/bench/tradeoff_*.csv), one thread:
//  - gravity (Evrard 5000 and 20000 particles): theta 0.9 / order 2 is on the Pareto front of
//    force error against cost in both, 9-16 % cheaper than 0.5 / 2 at a 99th-percentile error
//    of 0.5-1 %; theta 0.5 / order 4 is on both fronts at 2e-5-4e-5 (20-40x below the
//    default's) for 1.5-1.6x the cost, level with theta 0.3 / order 3 at 5000 particles and
//    cheaper at 20000. The adaptive criterion's max_relative_error 1e-4 costs no more than
//    1e-3 (within the noise) and leaves the final state 4x closer to direct summation; 1e-2
//    is the fast end.
//  - time-steps (Sedov 32^3): Courant factor 0.2 saves a third of the cost for an energy error
//    of 1.5 % (0.3 would be 6 %), 0.05 costs 1.9x for 8e-4 (default 0.1: 3e-3).
//  - SPH (Sedov 32^3): Wendland C4 at eta 1.5 (~150 neighbours, no pairing instability) lowers
//    the density L1 by 6 % and the energy error 3x for 1.9x the cost; a smaller eta than the
//    default saves 8 % for an 18 % larger L1, so "fast" keeps the default kernel.
constexpr PresetValue kPresets[] = {
  {"fast", "Gravity", "theta", "0.9"},
  {"fast", "Gravity", "max_relative_error", "1e-2"},
  {"fast", "SPH", "CFL_condition", "0.2"},
  {"accurate", "Gravity", "multipole_order", "4"},
  {"accurate", "Gravity", "max_relative_error", "1e-4"},
  {"accurate", "SPH", "CFL_condition", "0.05"},
  {"accurate", "SPH", "kernel", "wendland_c4"},
  {"accurate", "SPH", "resolution_eta", "1.5"},
};
// clang-format on

}  // namespace

std::span<const ParamSpec> parameter_table() { return kTable; }

std::span<const PresetValue> accuracy_presets() { return kPresets; }

}  // namespace banyan::scene
