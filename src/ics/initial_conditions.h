// Scene + initial conditions -> particles: from the scene's IC file or its built-in generator.
#pragma once

#include <string>
#include <vector>

#include <mpi.h>

#include "particles/particle_store.h"
#include "scene/scene.h"

namespace banyan::ics {

/// Loads (InitialConditions:file_name) or generates (InitialConditions:generator) the
/// particles, with exactly the fields the scene's modules need. Sets the scene's box from the
/// file's BoxSize or the generator unless Scene:box_size is given; refuses a file whose
/// Dimension differs from Scene:dimension. In a periodic box, particles outside [0, L) are
/// wrapped back in and counted in `warnings`. Throws InputError naming file and dataset.
/// With `comm` (several ranks; collective): this rank's slab, rows [N r / P, N (r + 1) / P) of
/// each species: read by each rank from the file (io::read_initial_conditions_slab), or taken
/// from the generator's set (built whole, identically, on every rank); the slabs then go to the
/// owners of their top cells (the engine's first rebuild).
particles::Particles load_initial_conditions(scene::Scene& scene, std::vector<std::string>* warnings = nullptr,
                                             MPI_Comm comm = MPI_COMM_NULL);

/// What load_initial_conditions does after reading or generating, for particles given another
/// way (the Python module's arrays): refuses an empty set (InputError naming `source`) and
/// wraps periodic coordinates into the box (counted in `warnings`). Collective with `comm`.
void finish_initial_conditions(const scene::Scene& scene, particles::Particles& particles, const std::string& source,
                               std::vector<std::string>* warnings = nullptr, MPI_Comm comm = MPI_COMM_NULL);

}  // namespace banyan::ics
