#include "io/atomic_file.h"

#include <fcntl.h>
#include <unistd.h>

#include <cstdio>
#include <fstream>
#include <system_error>

namespace banyan::io {

std::filesystem::path temporary_name(const std::filesystem::path& final_path) {
  auto tmp = final_path;
  tmp += ".tmp." + std::to_string(::getpid());
  return tmp;
}

void commit_file(const std::filesystem::path& tmp, const std::filesystem::path& final_path) {
  // fsync the data before the rename, so the new name never points at a partial file.
  int fd = ::open(tmp.c_str(), O_RDONLY);
  if (fd >= 0) {
    ::fsync(fd);
    ::close(fd);
  }
  std::filesystem::rename(tmp, final_path);
  int dfd = ::open(final_path.parent_path().empty() ? "." : final_path.parent_path().c_str(), O_RDONLY);
  if (dfd >= 0) {
    ::fsync(dfd);
    ::close(dfd);
  }
}

BackgroundCommit::~BackgroundCommit() {
  try {
    wait();
  } catch (...) {
    // Destroyed while unwinding or after the owner's last wait(): nothing left to tell.
  }
}

void BackgroundCommit::submit(std::vector<PendingFile> files) {
  wait();
  running_ = std::async(std::launch::async, [files = std::move(files)] {
    for (std::size_t i = 0; i < files.size(); ++i) {
      try {
        commit_file(files[i].tmp, files[i].final_path);
      } catch (...) {
        std::error_code ec;
        for (std::size_t j = i + 1; j < files.size(); ++j) std::filesystem::remove(files[j].tmp, ec);
        throw;
      }
    }
  });
}

void BackgroundCommit::wait() {
  if (running_.valid()) running_.get();  // get() leaves it invalid, also when it throws
}

void write_text(const std::filesystem::path& file, const std::string& text) {
  std::ofstream out(file, std::ios::binary | std::ios::trunc);
  if (!out) throw std::system_error(errno, std::generic_category(), "cannot write " + file.string());
  out << text;
  out.close();
  if (!out) throw std::system_error(errno, std::generic_category(), "cannot write " + file.string());
}

void write_text_atomic(const std::filesystem::path& final_path, const std::string& text) {
  const auto tmp = temporary_name(final_path);
  write_text(tmp, text);
  commit_file(tmp, final_path);
}

}  // namespace banyan::io
