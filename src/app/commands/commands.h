// The banyan commands: run, ic, check, params, tradeoff, partition. Each returns the process exit code.
#pragma once

#include <string>
#include <vector>

namespace banyan::app {

int main_dispatch(int argc, char** argv);

int command_run(const std::vector<std::string>& args);
int command_ic(const std::vector<std::string>& args);
int command_check(const std::vector<std::string>& args);
int command_params(const std::vector<std::string>& args);
int command_tradeoff(const std::vector<std::string>& args);
int command_partition(const std::vector<std::string>& args);

/// `banyan --version` text: version, git hash, compiler, SIMD targets.
std::string version_text();

}  // namespace banyan::app
