#include "support/test_support.h"

#include <cstdlib>

#include <array>
#include <cstdio>
#include <sys/wait.h>

namespace banyan::testing {

// BANYAN_TEST_SCRATCH / BANYAN_SOURCE_DIR in the environment: where a copied test program (the
// GPU bundle, jobscripts/gpu_bundle.sh) finds a writable folder and the scenes, in place of the
// build and source folders compiled in.
std::filesystem::path scratch_dir(const std::string& name) {
  const char* env = std::getenv("BANYAN_TEST_SCRATCH");
  auto dir = std::filesystem::path(env ? env : BANYAN_BINARY_DIR) / "test_scratch" / name;
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  return dir;
}

int run_command(const std::string& command, std::string* output) {
  std::string cmd = command + " 2>&1";
  FILE* pipe = popen(cmd.c_str(), "r");
  if (!pipe) return -1;
  std::array<char, 4096> buf;
  std::string out;
  while (std::fgets(buf.data(), buf.size(), pipe)) out += buf.data();
  int status = pclose(pipe);
  if (output) *output = out;
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

std::string banyan_exe() { return BANYAN_EXECUTABLE; }

std::filesystem::path source_path(const std::string& relative) {
  const char* env = std::getenv("BANYAN_SOURCE_DIR");
  return std::filesystem::path(env ? env : BANYAN_SOURCE_DIR) / relative;
}

}  // namespace banyan::testing
