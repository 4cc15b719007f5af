// The MPI environment of the process: initialised when a launcher (mpirun, mpiexec, srun)
// started it, absent otherwise, so that a plain `banyan run` needs no MPI at all. Errors found
// on any rank end every rank with one message and one exit code (README, "Many nodes").
#pragma once

#include <mpi.h>

#include <functional>
#include <stdexcept>
#include <string>

#include "base/error.h"

namespace banyan::mpi {

/// True when the environment shows an MPI launcher (Open MPI's, PMI or PMIx variables: mpirun,
/// mpiexec, srun).
bool launched_by_mpi();

/// MPI for the lifetime of the object: MPI_Init_thread (MPI_THREAD_MULTIPLE asked, what was
/// granted recorded) when launched_by_mpi(), nothing otherwise; MPI_Finalize at the end.
class Session {
 public:
  Session(int& argc, char**& argv);
  ~Session();
  Session(const Session&) = delete;
  Session& operator=(const Session&) = delete;
};

/// True between MPI_Init_thread and MPI_Finalize.
bool active();
/// This process's rank in MPI_COMM_WORLD (0 without MPI).
int rank();
/// Number of ranks (1 without MPI).
int size();
/// The thread level MPI granted ("single", "funneled", "serialized", "multiple"; "none" without MPI).
std::string thread_level();

/// Runs `body` on every rank and agrees on the outcome: when any rank throws, every rank returns
/// the exit code of the lowest failing rank and rank 0 alone prints its message to stderr as
/// "banyan COMMAND: error: MESSAGE" (with "(rank R of N)" under several ranks). `body` must not
/// wait on other ranks, or a rank that failed before it would leave them waiting: in-step
/// failures use abort_all instead. Returns body's exit code when no rank failed.
int run_agreed(const std::string& command, const std::function<int()>& body);

/// The lowest rank of `comm` where `failed` is true, or the size of `comm` when it is nowhere
/// (collective).
int lowest_failing_rank(bool failed, MPI_Comm comm);

/// `text` as rank `root` has it, on every rank of `comm` (collective).
void broadcast_string(std::string& text, int root, MPI_Comm comm);

/// Runs `body`, which must not wait on other ranks, on every rank of `comm`; when it throws on
/// some, every rank throws the exception of the lowest of them (its kind: InputError,
/// NumericalError, std::invalid_argument, else std::runtime_error; and its message), so that no
/// rank is left waiting in a collective the others skip. MPI_COMM_NULL: just runs `body`.
template <class Body>
void agreed(MPI_Comm comm, Body&& body) {
  if (comm == MPI_COMM_NULL) return body();
  enum Kind : int { none = 0, input, numerical, invalid_argument, other };
  int kind = none;
  std::string message;
  try {
    body();
  } catch (const InputError& e) {
    kind = input, message = e.what();
  } catch (const NumericalError& e) {
    kind = numerical, message = e.what();
  } catch (const std::invalid_argument& e) {
    kind = invalid_argument, message = e.what();
  } catch (const std::exception& e) {
    kind = other, message = e.what();
  }
  int size = 1;
  MPI_Comm_size(comm, &size);
  const int first = lowest_failing_rank(kind != none, comm);
  if (first == size) return;
  MPI_Bcast(&kind, 1, MPI_INT, first, comm);
  broadcast_string(message, first, comm);
  switch (kind) {
    case input: throw InputError(message);
    case numerical: throw NumericalError(message);
    case invalid_argument: throw std::invalid_argument(message);
    default: throw std::runtime_error(message);
  }
}

/// Ends every rank now with `code` after printing `message` (a failure that other ranks may be
/// waiting on: MPI_Abort); without MPI prints it and calls std::exit(code).
[[noreturn]] void abort_all(int code, const std::string& message);

}  // namespace banyan::mpi
