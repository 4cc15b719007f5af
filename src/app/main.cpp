// banyan: command-line entry point. Dispatches to the commands in app/commands/, inside MPI
// when a launcher started the process (base/mpi.h).
#include "app/commands/commands.h"
#include "base/heap.h"
#include "base/mpi.h"

int main(int argc, char** argv) {
  banyan::mpi::Session mpi(argc, argv);
  banyan::heap::keep_freed_memory();
  return banyan::app::main_dispatch(argc, argv);
}
