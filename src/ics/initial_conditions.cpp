#include "ics/initial_conditions.h"

#include "domain/exchange.h"

#include <cmath>

#include "base/error.h"
#include "hydro/kernels.h"
#include "ics/generators.h"
#include "io/snapshot.h"

namespace banyan::ics {

using particles::Field;

particles::Particles load_initial_conditions(scene::Scene& scene, std::vector<std::string>* warnings,
                                             MPI_Comm comm) {
  auto particles = particles::Particles::for_modules(scene.modules);
  const bool box_given = scene.params.given("Scene", "box_size");
  std::string source;
  if (auto file = scene.params.get_string_opt("InitialConditions", "file_name")) {
    source = *file;
    // GADGET files hold the kernel support radius: h = SmoothingLength / gamma_K of the run's kernel.
    const double support_over_h =
        scene.modules.hydro
            ? hydro::kernel_info(hydro::kernel_from_name(scene.params.get_string("SPH", "kernel")),
                                 scene.dimension)
                  .support_factor
            : 0.0;
    const auto header = comm == MPI_COMM_NULL
                            ? io::read_initial_conditions(*file, particles, support_over_h)
                            : io::read_initial_conditions_slab(*file, particles, support_over_h, comm).header;
    if (header.smoothing_length_convention == io::SmoothingLengthConvention::support_radius &&
        header.smoothing_length_origin.starts_with("GADGET") && warnings)
      warnings->push_back(*file + ": " + header.smoothing_length_origin +
                          ": SmoothingLength read as the kernel support radius, h = SmoothingLength / " +
                          std::to_string(header.smoothing_length_divisor));
    if (header.dimension != 0 && header.dimension != scene.dimension)
      throw InputError(*file + ": /Header Dimension=" + std::to_string(header.dimension) +
                       " differs from the scene's Scene:dimension=" + std::to_string(scene.dimension));
    if (!box_given) {
      if (!header.has_box) throw InputError(*file + ": /Header has no BoxSize; set Scene:box_size");
      scene.set_box(header.box_size);
    }
    const double factor = scene.params.get_real("InitialConditions", "cleanup_h_factor");
    if (factor != 1 && particles.gas().has(Field::smoothing_length)) {
      double* h = particles.gas().data<double>(Field::smoothing_length);
      for (std::size_t i = 0; i < particles.gas().size(); ++i) h[i] *= factor;
    }
  } else {
    const auto problem = scene.params.get_string("InitialConditions", "generator");
    source = "generator " + problem;
    const auto box = generate(problem, scene.params, particles);
    if (!box_given) scene.set_box(box.box_size);
    if (comm != MPI_COMM_NULL) {
      int rank = 0, size = 1;
      MPI_Comm_rank(comm, &rank);
      MPI_Comm_size(comm, &size);
      particles = domain::slab_of(particles, rank, size);
    }
  }
  finish_initial_conditions(scene, particles, source, warnings, comm);
  return particles;
}

void finish_initial_conditions(const scene::Scene& scene, particles::Particles& particles, const std::string& source,
                               std::vector<std::string>* warnings, MPI_Comm comm) {
  unsigned long long total = particles.total();
  if (comm != MPI_COMM_NULL) MPI_Allreduce(MPI_IN_PLACE, &total, 1, MPI_UNSIGNED_LONG_LONG, MPI_SUM, comm);
  if (total == 0) throw InputError(source + ": no particles");

  if (scene.boundary == scene::Boundary::periodic) {
    std::size_t wrapped = 0;
    for (auto& store : particles.species) {
      for (int d = 0; d < scene.dimension; ++d) {
        const double L = scene.box_size[d];
        double* x = store.data<double>(Field::coordinates, d);
        for (std::size_t i = 0; i < store.size(); ++i) {
          if (x[i] >= 0 && x[i] < L) continue;
          double y = x[i] - L * std::floor(x[i] / L);
          if (y >= L) y = 0;
          x[i] = y;
          ++wrapped;
        }
      }
    }
    unsigned long long all = wrapped;
    if (comm != MPI_COMM_NULL) MPI_Allreduce(MPI_IN_PLACE, &all, 1, MPI_UNSIGNED_LONG_LONG, MPI_SUM, comm);
    wrapped = all;
    if (wrapped && warnings)
      warnings->push_back(source + ": " + std::to_string(wrapped) +
                          " coordinates outside the periodic box [0, BoxSize) were wrapped back in");
  }
}

}  // namespace banyan::ics
