#include "base/mpi.h"

#include <mpi.h>

#include <algorithm>
#include <cstdlib>
#include <exception>
#include <iostream>
#include <vector>

#include "base/error.h"

namespace banyan::mpi {
namespace {
int g_rank = 0, g_size = 1, g_provided = -1;
bool g_active = false;

bool has_env(const char* name) {
  const char* v = std::getenv(name);
  return v && *v;
}
}  // namespace

bool launched_by_mpi() {
  // Open MPI's mpirun, PMIx (Open MPI 4+, srun --mpi=pmix), PMI-1/2 (MPICH's hydra, srun).
  return has_env("OMPI_COMM_WORLD_SIZE") || has_env("PMIX_RANK") || has_env("PMI_RANK") ||
         has_env("PMI_SIZE");
}

Session::Session(int& argc, char**& argv) {
  if (!launched_by_mpi()) return;
  MPI_Init_thread(&argc, &argv, MPI_THREAD_MULTIPLE, &g_provided);
  MPI_Comm_rank(MPI_COMM_WORLD, &g_rank);
  MPI_Comm_size(MPI_COMM_WORLD, &g_size);
  g_active = true;
}

Session::~Session() {
  if (!g_active) return;
  g_active = false;
  MPI_Finalize();
}

bool active() { return g_active; }
int rank() { return g_rank; }
int size() { return g_size; }

std::string thread_level() {
  if (!g_active) return "none";
  switch (g_provided) {
    case MPI_THREAD_SINGLE: return "single";
    case MPI_THREAD_FUNNELED: return "funneled";
    case MPI_THREAD_SERIALIZED: return "serialized";
    default: return "multiple";
  }
}

int lowest_failing_rank(bool failed, MPI_Comm comm) {
  int rank = 0, size = 1;
  MPI_Comm_rank(comm, &rank);
  MPI_Comm_size(comm, &size);
  const int mine = failed ? rank : size;
  int first = size;
  MPI_Allreduce(&mine, &first, 1, MPI_INT, MPI_MIN, comm);
  return first;
}

void broadcast_string(std::string& text, int root, MPI_Comm comm) {
  unsigned long long length = text.size();
  MPI_Bcast(&length, 1, MPI_UNSIGNED_LONG_LONG, root, comm);
  text.resize(static_cast<std::size_t>(length));
  // MPI counts are int: long texts go in pieces.
  constexpr std::size_t kPiece = std::size_t(1) << 30;
  for (std::size_t at = 0; at < text.size(); at += kPiece)
    MPI_Bcast(text.data() + at, static_cast<int>(std::min(kPiece, text.size() - at)), MPI_CHAR, root, comm);
}

int run_agreed(const std::string& command, const std::function<int()>& body) {
  int code = 0;
  std::string message;
  bool failed = false;
  try {
    code = body();
  } catch (const std::exception& e) {
    failed = true;
    code = static_cast<int>(exit_code_of(e));
    message = (code == static_cast<int>(ExitCode::internal) ? "internal error: " : "error: ") + std::string(e.what());
  }
  if (!g_active || g_size == 1) {
    if (failed) std::cerr << "banyan " << command << ": " << message << "\n";
    return code;
  }
  // The lowest failing rank speaks for all: its code and its message.
  const int first = lowest_failing_rank(failed, MPI_COMM_WORLD);
  if (first == g_size) return code;
  int agreed_code = code;
  MPI_Bcast(&agreed_code, 1, MPI_INT, first, MPI_COMM_WORLD);
  broadcast_string(message, first, MPI_COMM_WORLD);
  if (g_rank == 0) {
    // "error: ..." or "internal error: ...": the rank goes before the colon of the kind.
    const std::string& said = message;
    const auto colon = said.find(": ");
    const std::string where = " (rank " + std::to_string(first) + " of " + std::to_string(g_size) + ")";
    std::cerr << "banyan " << command << ": " << said.substr(0, colon) << where << said.substr(colon) << "\n";
  }
  return agreed_code;
}

void abort_all(int code, const std::string& message) {
  std::cerr << message << "\n";
  std::cerr.flush();
  if (g_active) MPI_Abort(MPI_COMM_WORLD, code);
  std::exit(code);
}

}  // namespace banyan::mpi
