// The Python module `banyan` (its compiled part, `banyan._banyan`; src/python/banyan/__init__.py
// wraps it): scenes, simulations driven step by step on the same engine as `banyan run`,
// particle fields as NumPy views of the engine's own arrays, initial conditions from arrays.
// The engine runs with the GIL released; Ctrl-C is seen between steps (checkpoint kept).
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>
#include <pybind11/stl/filesystem.h>

#include <omp.h>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <algorithm>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "app/analytic/kelvin_helmholtz.h"
#include "base/error.h"
#include "build_info.h"
#include "engine/engine.h"
#include "ics/initial_conditions.h"
#include "io/checkpoint.h"
#include "particles/fields.h"
#include "particles/particle_store.h"
#include "scene/scene.h"

namespace py = pybind11;
using namespace banyan;

namespace {

/// "Section:key" -> value given as -P Section:key:value (Python booleans as YAML's true/false).
std::vector<std::string> override_strings(const std::map<std::string, py::object>& overrides) {
  std::vector<std::string> out;
  for (const auto& [key, value] : overrides) {
    std::string text;
    if (py::isinstance<py::bool_>(value))
      text = value.cast<bool>() ? "true" : "false";
    else
      text = py::str(value).cast<std::string>();
    out.push_back(key + ":" + text);
  }
  return out;
}

/// A validated scene, with what it was loaded from (for run.log's "how to resume" line).
struct PyScene {
  scene::Scene scene;
  std::string file;
  std::vector<std::string> overrides;
};

PyScene load_scene(const std::string& file, const std::map<std::string, py::object>& overrides) {
  auto strings = override_strings(overrides);
  auto scene = scene::Scene::load(file, strings);
  return PyScene{std::move(scene), file, std::move(strings)};
}

const particles::FieldInfo* field_named(const std::string& name) {
  for (const auto& fi : particles::field_table())
    if (fi.name == name) return &fi;
  return nullptr;
}

py::dtype dtype_of(particles::DataType t) {
  switch (t) {
    case particles::DataType::f64: return py::dtype::of<double>();
    case particles::DataType::f32: return py::dtype::of<float>();
    case particles::DataType::i64: return py::dtype::of<std::int64_t>();
    case particles::DataType::u64: return py::dtype::of<std::uint64_t>();
    case particles::DataType::i8: return py::dtype::of<std::int8_t>();
  }
  throw std::logic_error("unknown field type");
}

/// Initial conditions given as arrays: fields by their snapshot names, per species.
struct PyInitialConditions {
  std::map<std::string, py::array> gas, collisionless;
  std::vector<double> box;
  py::object periodic;  // None: the scene's boundary
};

/// The IC reader's checks of n rows of a field (row-major, as NumPy gives them): finite, and
/// > 0 (masses, smoothing lengths) or >= 0 (internal energies); InputError naming the field
/// and the particle, after `where`.
void check_values(const std::string& where, const particles::FieldInfo& fi, const double* in, std::size_t n) {
  using particles::Field;
  const auto components = std::size_t(fi.components);
  const bool positive = fi.id == Field::masses || fi.id == Field::smoothing_length;
  const bool non_negative = fi.id == Field::internal_energy;
  for (std::size_t k = 0; k < n * components; ++k) {
    const double x = in[k];
    if (!std::isfinite(x) || (positive && !(x > 0)) || (non_negative && !(x >= 0)))
      throw InputError(where + std::string(fi.name) + " of particle " + std::to_string(k / components) + " is " +
                       std::to_string(x) +
                       (positive ? ", must be finite and > 0" : non_negative ? ", must be finite and >= 0" : ", must be finite"));
  }
}

/// n rows of `components` values (row-major) into the store's layout: component c of particle i
/// at out[c n + i].
void copy_rows(const double* in, std::size_t n, int components, double* out) {
  for (std::size_t i = 0; i < n; ++i)
    for (int c = 0; c < components; ++c) out[std::size_t(c) * n + i] = in[i * std::size_t(components) + std::size_t(c)];
}

/// Fills `store` (resized) from `arrays` (each with the field's components as columns), with
/// the checks the IC reader makes: the fields a species cannot run without, finite values,
/// positive masses and smoothing lengths, non-negative internal energies. IDs, when not given,
/// are numbered on from `next_id`; velocities default to 0.
void fill_store(particles::ParticleStore& store, const std::map<std::string, py::array>& arrays, const char* species,
                std::uint64_t& next_id) {
  using particles::Field;
  const std::string where = std::string("InitialConditions(") + species + "=...)";
  if (arrays.empty()) return;
  std::size_t n = 0;
  bool first = true;
  for (const auto& [name, a] : arrays) {
    if (first) n = std::size_t(a.shape(0)), first = false;
    if (std::size_t(a.shape(0)) != n)
      throw InputError(where + ": field " + name + " has " + std::to_string(a.shape(0)) + " rows where another has " +
                       std::to_string(n));
  }
  store.resize(n);
  for (const auto& [name, a] : arrays) {
    const auto* fi = field_named(name);
    if (!fi || !fi->in_ics || !store.has(fi->id)) {
      std::string known;
      for (auto f : store.fields())
        if (particles::info(f).in_ics) known += std::string(known.empty() ? "" : ", ") + std::string(particles::info(f).name);
      throw InputError(where + ": '" + name + "' is not a field read from initial conditions in this scene (it reads: " +
                       known + ")");
    }
    const int components = fi->components;
    if (!(a.ndim() == 1 && components == 1) && !(a.ndim() == 2 && a.shape(1) == components))
      throw InputError(where + ": " + name + " must have shape (N" +
                       (components > 1 ? ", " + std::to_string(components) : std::string()) + ")");
    if (fi->type == particles::DataType::u64) {
      auto v = py::array_t<std::uint64_t, py::array::forcecast>(a);
      std::memcpy(store.bytes(fi->id).data(), v.data(), n * sizeof(std::uint64_t));
      continue;
    }
    if (fi->type != particles::DataType::f64) throw InputError(where + ": " + name + " cannot be given");
    auto v = py::array_t<double, py::array::c_style | py::array::forcecast>(a);
    check_values(where + ": ", *fi, v.data(), n);
    copy_rows(v.data(), n, components, reinterpret_cast<double*>(store.bytes(fi->id).data()));
  }
  for (Field f : {Field::coordinates, Field::masses, Field::smoothing_length, Field::internal_energy})
    if (store.has(f) && !arrays.count(std::string(particles::info(f).name)))
      throw InputError(where + ": missing " + std::string(particles::info(f).name));
  if (!arrays.count("ParticleIDs")) {
    auto* id = store.data<std::uint64_t>(Field::particle_ids);
    for (std::size_t i = 0; i < n; ++i) id[i] = next_id++;
  } else {
    const auto* id = store.data<std::uint64_t>(Field::particle_ids);
    for (std::size_t i = 0; i < n; ++i) next_id = std::max(next_id, id[i] + 1);
  }
  // Velocities not given: at rest (the store starts zeroed).
}

class Simulation {
 public:
  Simulation(PyScene scene, int threads, const std::string& output, const PyInitialConditions* ics) {
    engine::RunOptions options;
    options.threads = threads;
    options.quiet = true;
    options.scene_file = scene.file;
    options.overrides = scene.overrides;
    options.output_dir = output.empty() ? std::filesystem::path("runs") / std::filesystem::path(scene.file).stem()
                                        : std::filesystem::path(output);
    omp_set_num_threads(threads);
    particles::Particles particles;
    if (ics) {
      // The boundary is the scene's (validated with it: e.g. periodic self-gravity is refused),
      // so a `periodic` that differs loads the scene again with it.
      if (!ics->periodic.is_none()) {
        const bool periodic = ics->periodic.cast<bool>();
        if (periodic != (scene.scene.boundary == scene::Boundary::periodic)) {
          scene.overrides.push_back(std::string("Scene:boundary:") + (periodic ? "periodic" : "open"));
          scene.scene = scene::Scene::load(scene.file, scene.overrides);
        }
      }
      particles = particles::Particles::for_modules(scene.scene.modules);
      std::uint64_t next_id = 1;
      fill_store(particles.gas(), ics->gas, "gas", next_id);
      fill_store(particles.collisionless(), ics->collisionless, "collisionless", next_id);
      if (!ics->box.empty()) {
        if (ics->box.size() != 3 || !(ics->box[0] > 0 && ics->box[1] > 0 && ics->box[2] > 0))
          throw InputError("InitialConditions(box=...): three sides > 0");
        if (!scene.scene.params.given("Scene", "box_size")) scene.scene.set_box({ics->box[0], ics->box[1], ics->box[2]});
      } else if (!scene.scene.params.given("Scene", "box_size")) {
        throw InputError("InitialConditions: no box given and the scene sets no Scene:box_size");
      }
      ics::finish_initial_conditions(scene.scene, particles, "InitialConditions (arrays)");
    } else {
      particles = ics::load_initial_conditions(scene.scene, nullptr, MPI_COMM_NULL);
    }
    engine_ = std::make_unique<engine::Engine>(std::move(scene.scene), std::move(particles), options);
  }

  explicit Simulation(std::unique_ptr<engine::Engine> e) : engine_(std::move(e)) {}

  static std::unique_ptr<Simulation> restart(const std::string& dir, int threads,
                                             const std::map<std::string, py::object>& overrides,
                                             const std::string& output) {
    engine::RunOptions options;
    options.threads = threads;
    options.quiet = true;
    // The outputs go on in `output`, by default the folder the checkpoint folder is in (where
    // the checkpointed run wrote; its statistics.csv is cut back to the checkpoint's rows).
    std::filesystem::path checkpoint_dir = dir;
    options.output_dir = !output.empty() ? std::filesystem::path(output)
                         : std::filesystem::exists(io::checkpoint_file(checkpoint_dir)) ? checkpoint_dir.parent_path()
                                                                                         : checkpoint_dir;
    omp_set_num_threads(threads);
    auto checkpoint = io::read_checkpoint_share(dir, 0, 1);
    // (A prvalue initialises the new object itself: the engine never moves.)
    std::unique_ptr<engine::Engine> engine(
        new engine::Engine(engine::Engine::from_checkpoint(std::move(checkpoint), options, override_strings(overrides))));
    return std::make_unique<Simulation>(std::move(engine));
  }

  /// Advances one step; false once finished. KeyboardInterrupt: checkpoint, then raise.
  bool step() {
    bool more;
    {
      py::gil_scoped_release release;
      more = engine_->advance();
      engine_->wait_for_outputs();  // a snapshot of this step is in place when step() returns
    }
    check_signals();
    if (!more) finish_once();
    return more;
  }

  /// Whole steps until the time reaches `until` (or the end); None: to the end. With
  /// `synchronise`, on until a step end where every particle ends its step.
  void run(py::object until, bool synchronise) {
    const bool to_end = until.is_none();
    const double t_stop = to_end ? 0.0 : until.cast<double>();
    {
      py::gil_scoped_release release;
      engine_->begin();
    }
    while (!engine_->finished()) {
      if (!to_end && engine_->time() >= t_stop && (!synchronise || engine_->synchronised())) break;
      {
        py::gil_scoped_release release;
        engine_->advance();
      }
      check_signals();
    }
    {
      py::gil_scoped_release release;
      engine_->wait_for_outputs();  // the snapshots are in place when run() returns
    }
    if (engine_->finished()) finish_once();
  }

  /// At the end of the run, once: what `banyan run` does after its last step (the last
  /// checkpoint, run.log's closing lines).
  void finish_once() {
    if (finished_logged_) return;
    finished_logged_ = true;
    py::gil_scoped_release release;
    engine_->finish();
  }

  engine::Engine& engine() { return *engine_; }

  /// Sets Velocities or InternalEnergy of every particle of `species` before the first step
  /// (the set-up of a scene from Python: e.g. a blast's energy), with the IC reader's checks.
  void set_field(int species, const std::string& name, py::array values) {
    using particles::Field;
    const auto* fi = field_named(name);
    if (!fi || (fi->id != Field::velocities && fi->id != Field::internal_energy))
      throw InputError("only Velocities and InternalEnergy can be set (" + name + " cannot)");
    if (engine_->begun() && (!engine_->synchronised() || engine_->finished()))
      throw InputError(name + " can be set before the first step, or at a step end where every particle ends its "
                       "step (sim.synchronised; run(until=t, synchronise=True) stops at one), before the run's end");
    const auto& store = engine_->particles().species[species];
    if (!store.has(fi->id)) throw InputError("this species has no " + name);
    const std::size_t n = store.size();
    const int components = fi->components;
    auto v = py::array_t<double, py::array::c_style | py::array::forcecast>(values);
    const bool shape_ok = components == 1 ? (v.ndim() == 1 && std::size_t(v.shape(0)) == n)
                                          : (v.ndim() == 2 && std::size_t(v.shape(0)) == n && v.shape(1) == components);
    if (!shape_ok)
      throw InputError(name + " must have shape (" + std::to_string(n) +
                       (components > 1 ? ", " + std::to_string(components) : std::string()) + ")");
    const double* in = v.data();
    check_values("", *fi, in, n);
    auto write = [&](particles::Particles& p) { copy_rows(in, n, components, p.species[species].data<double>(fi->id, 0)); };
    if (!engine_->begun()) {
      write(engine_->initial_particles());
    } else {
      py::gil_scoped_release release;
      engine_->change_particles(write);
    }
  }

  /// A field at the current time, as a copy (velocities and energies predicted, see Engine).
  py::array at_time(int species, const std::string& name) {
    const auto* fi = field_named(name);
    const auto& store = engine_->particles().species[species];
    if (!fi || !store.has(fi->id) || fi->type != particles::DataType::f64)
      throw py::key_error("no real-valued field '" + name + "' in this species");
    engine_->begin();
    auto values = engine_->values_at_time(species, fi->id);
    const auto n = py::ssize_t(store.size());
    const std::vector<py::ssize_t> shape =
        fi->components == 1 ? std::vector<py::ssize_t>{n} : std::vector<py::ssize_t>{n, py::ssize_t(fi->components)};
    py::array_t<double> out(shape);
    double* o = out.mutable_data();
    for (py::ssize_t i = 0; i < n; ++i)
      for (int c = 0; c < fi->components; ++c) o[i * fi->components + c] = values[std::size_t(c) * std::size_t(n) + std::size_t(i)];
    return out;
  }

  py::dict statistics() {
    engine_->begin();
    const auto s = engine_->statistics_now();
    py::dict d;
    d["step"] = engine_->step();
    d["time"] = engine_->time();
    d["e_kin"] = s.e_kin;
    d["e_int"] = s.e_int;
    d["e_pot"] = s.e_pot;
    d["e_tot"] = s.e_tot();
    d["momentum"] = py::make_tuple(s.momentum[0], s.momentum[1], s.momentum[2]);
    d["angular_momentum"] = py::make_tuple(s.angular_momentum[0], s.angular_momentum[1], s.angular_momentum[2]);
    d["mass"] = s.mass;
    d["synchronised"] = engine_->synchronised();
    return d;
  }

  /// Read-only NumPy view of a field of `species` (no copy): shape (N) or (N, components).
  /// Before the first step the fields of the initial conditions are those given; any other
  /// field is computed first (the first forces: the run begins).
  py::array field(int species, const std::string& name, py::object owner) {
    const auto* fi = field_named(name);
    if (!fi || !fi->in_ics) engine_->begin();
    const auto& store = engine_->particles().species[species];
    if (!fi || !store.has(fi->id)) {
      std::string known;
      for (auto f : store.fields()) known += std::string(known.empty() ? "" : ", ") + std::string(particles::info(f).name);
      throw py::key_error("no field '" + name + "' in this species; it has: " + known);
    }
    const std::size_t n = store.size();
    const auto dt = dtype_of(fi->type);
    const auto elem = py::ssize_t(dt.itemsize());
    const void* data = store.bytes(fi->id).data();
    py::array a = fi->components == 1
                      ? py::array(dt, {py::ssize_t(n)}, {elem}, data, owner)
                      : py::array(dt, {py::ssize_t(n), py::ssize_t(fi->components)}, {elem, elem * py::ssize_t(n)},
                                  data, owner);
    py::detail::array_proxy(a.ptr())->flags &= ~py::detail::npy_api::NPY_ARRAY_WRITEABLE_;
    return a;
  }

 private:
  void check_signals() {
    if (PyErr_CheckSignals() != 0) {
      // Ctrl-C (or another signal's exception): a checkpoint to resume from, then the exception.
      py::error_already_set e;
      {
        py::gil_scoped_release release;
        engine_->checkpoint();
      }
      throw e;
    }
  }

  std::unique_ptr<engine::Engine> engine_;
  bool finished_logged_ = false;
};

}  // namespace

PYBIND11_MODULE(_banyan, m) {
  m.doc() = "Banyan: smoothed particle hydrodynamics with self-gravity (compiled part)";
  m.attr("__version__") = BANYAN_VERSION;
  m.attr("git_hash") = BANYAN_GIT_HASH;
  m.attr("executable") = BANYAN_EXECUTABLE;  // the banyan program of this build (tradeoff runs it)
  static py::exception<InputError> input_error(m, "InputError", PyExc_ValueError);
  static py::exception<NumericalError> numerical_error(m, "NumericalError", PyExc_ArithmeticError);
  py::register_exception_translator([](std::exception_ptr p) {
    try {
      if (p) std::rethrow_exception(p);
    } catch (const InputError& e) {
      PyErr_SetString(input_error.ptr(), e.what());
    } catch (const NumericalError& e) {
      PyErr_SetString(numerical_error.ptr(), e.what());
    }
  });

  py::class_<PyScene>(m, "Scene")
      .def_static("load", &load_scene, py::arg("path"), py::arg("overrides") = std::map<std::string, py::object>{},
                  "A scene file with -P style overrides {'Section:key': value}; InputError with the command "
                  "line's message when it is not valid")
      .def_property_readonly("file", [](const PyScene& s) { return s.file; })
      .def("get", [](const PyScene& s, const std::string& section,
                     const std::string& key) { return s.scene.params.get_string(section, key); },
           "The value of Section:key as the scene resolved it (defaults included), as text")
      .def_property_readonly("dimension", [](const PyScene& s) { return s.scene.dimension; })
      .def_property_readonly("periodic", [](const PyScene& s) { return s.scene.boundary == scene::Boundary::periodic; })
      .def_property_readonly("box", [](const PyScene& s) {
        return py::make_tuple(s.scene.box_size[0], s.scene.box_size[1], s.scene.box_size[2]);
      });

  py::class_<PyInitialConditions>(m, "InitialConditions")
      .def(py::init([](std::map<std::string, py::array> gas, std::map<std::string, py::array> collisionless,
                       std::vector<double> box, py::object periodic) {
             return PyInitialConditions{std::move(gas), std::move(collisionless), std::move(box), std::move(periodic)};
           }),
           py::arg("gas") = std::map<std::string, py::array>{},
           py::arg("collisionless") = std::map<std::string, py::array>{}, py::arg("box") = std::vector<double>{},
           py::arg("periodic") = py::none());

  py::class_<Simulation>(m, "Simulation")
      .def(py::init([](PyScene scene, int threads, const std::string& output, const PyInitialConditions* ics) {
             return std::make_unique<Simulation>(std::move(scene), threads, output, ics);
           }),
           py::arg("scene"), py::arg("threads") = 1, py::arg("output") = "", py::arg("ics") = nullptr)
      .def_static("restart", &Simulation::restart, py::arg("checkpoint"), py::arg("threads") = 1,
                  py::arg("overrides") = std::map<std::string, py::object>{}, py::arg("output") = "")
      .def("step", &Simulation::step, "One step; False once the run reached its end")
      .def("run", &Simulation::run, py::arg("until") = py::none(), py::arg("synchronise") = false,
           "Whole steps until the time reaches `until`, or to the end (None); with synchronise, on until "
           "every particle ends its step")
      .def("_at_time", &Simulation::at_time)
      .def_property_readonly("time", [](Simulation& s) { return s.engine().time(); })
      .def_property_readonly("steps", [](Simulation& s) { return s.engine().step(); })
      .def_property_readonly("finished", [](Simulation& s) { return s.engine().finished(); })
      .def_property_readonly("synchronised", [](Simulation& s) { return s.engine().synchronised(); })
      .def_property_readonly("output", [](Simulation& s) { return s.engine().output_dir(); })
      .def_property_readonly("box", [](Simulation& s) {
        const auto& b = s.engine().scene().box_size;
        return py::make_tuple(b[0], b[1], b[2]);
      })
      .def_property_readonly("periodic",
                             [](Simulation& s) { return s.engine().scene().boundary == scene::Boundary::periodic; })
      .def("statistics", &Simulation::statistics)
      .def("write_snapshot", [](Simulation& s, const std::filesystem::path& p) {
        py::gil_scoped_release release;
        s.engine().write_snapshot_file(p);
      })
      .def("checkpoint", [](Simulation& s, const std::filesystem::path& dir) {
        py::gil_scoped_release release;
        s.engine().checkpoint_to(dir);
      })
      .def("_field", [](py::object self, int species, const std::string& name) {
        return self.cast<Simulation&>().field(species, name, self);
      })
      .def("set", [](Simulation& s, const std::map<std::string, py::object>& changes) {
        s.engine().begin();
        s.engine().change_parameters(override_strings(changes));
      }, "Changes parameters between steps: {'Section:key': value}")
      .def("_parameter", [](Simulation& s, const std::string& section, const std::string& key) {
        return s.engine().scene().params.get_string(section, key);
      })
      .def("_set_field", &Simulation::set_field)
      .def_property_readonly("begun", [](Simulation& s) { return s.engine().begun(); })
      .def("_fields", [](Simulation& s, int species) {
        std::vector<std::string> names;
        for (auto f : s.engine().particles().species[species].fields()) names.emplace_back(particles::info(f).name);
        return names;
      })
      .def("_units", [](Simulation& s, const std::string& name) {
        const auto* fi = field_named(name);
        if (!fi) throw py::key_error("no field '" + name + "'");
        py::dict d;
        d["mass"] = fi->units.mass, d["length"] = fi->units.length, d["time"] = fi->units.time,
        d["temperature"] = fi->units.temperature;
        d["to_cgs"] = s.engine().scene().units.conversion_to_cgs(fi->units);
        d["description"] = std::string(fi->description);
        return d;
      });

  // The measures `banyan tradeoff` judges runs by, for scripts that read snapshots themselves.
  auto analytic_module = m.def_submodule("analytic", "Errors against the standard problems' references");
  analytic_module.def(
      "kh_mode",
      [](py::array_t<double, py::array::c_style | py::array::forcecast> x,
         py::array_t<double, py::array::c_style | py::array::forcecast> y,
         py::array_t<double, py::array::c_style | py::array::forcecast> vy,
         py::array_t<double, py::array::c_style | py::array::forcecast> h) {
        auto span = [](const py::array_t<double, py::array::c_style | py::array::forcecast>& a) {
          return std::span<const double>(a.data(), static_cast<std::size_t>(a.size()));
        };
        return app::analytic::kh_mode_amplitude(span(x), span(y), span(vy), span(h));
      },
      py::arg("x"), py::arg("y"), py::arg("vy"), py::arg("h"),
      "Kelvin-Helmholtz mode amplitude M of McNally, Lyra & Passy (2012, eqs. 6-9) of gas in the unit box");
  analytic_module.def(
      "kh_reference",
      [] {
        const auto& curve = app::analytic::kh_reference_curve();
        py::array_t<double> t(static_cast<py::ssize_t>(curve.size())), mode(static_cast<py::ssize_t>(curve.size()));
        for (std::size_t i = 0; i < curve.size(); ++i) t.mutable_at(i) = curve[i].first, mode.mutable_at(i) = curve[i].second;
        return py::make_tuple(t, mode);
      },
      "(t, M) of McNally et al.'s Pencil Code 4096^2 reference (their fig. 4), every 0.1 in t");
}
