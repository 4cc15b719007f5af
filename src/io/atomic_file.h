// Files written under a temporary name and renamed into place when complete, so a kill at any
// moment leaves the previous version intact.
#pragma once

#include <filesystem>
#include <future>
#include <string>
#include <vector>

namespace banyan::io {

/// Temporary name next to `final_path` (same folder, so rename is atomic).
std::filesystem::path temporary_name(const std::filesystem::path& final_path);
/// Flushes `tmp` to disk and renames it onto `final_path` (atomic on POSIX file systems).
void commit_file(const std::filesystem::path& tmp, const std::filesystem::path& final_path);
/// Writes `text` to `file` (as it goes: not atomic); std::system_error naming the file.
void write_text(const std::filesystem::path& file, const std::string& text);
/// Writes `text` to `final_path` atomically.
void write_text_atomic(const std::filesystem::path& final_path, const std::string& text);

/// A file written under its temporary name, and where it goes.
struct PendingFile {
  std::filesystem::path tmp, final_path;
};

/// commit_file on a thread of its own, so that the flush to disk (a snapshot's tens of
/// milliseconds, which the run's threads would otherwise wait for) overlaps the next steps.
/// One commit at a time, in order: submit() first waits for the one before. The owner calls
/// wait() wherever a file must be in place (before a checkpoint names it, at the end of a run,
/// before returning control to a caller that may open it).
class BackgroundCommit {
 public:
  BackgroundCommit() = default;
  BackgroundCommit(const BackgroundCommit&) = delete;
  BackgroundCommit& operator=(const BackgroundCommit&) = delete;
  /// Waits for a commit still running (its failure is not reported: call wait() first).
  ~BackgroundCommit();
  /// Starts commit_file of each of `files`, in their order, after the last commit completed;
  /// throws the last commit's failure, if it failed, and then starts nothing. A file that fails
  /// stays under its temporary name, and the files after it, which describe it (a snapshot's
  /// sidecar), are removed.
  void submit(std::vector<PendingFile> files);
  /// Returns when every submitted commit is done; throws the failure of the last one (the
  /// exception commit_file threw, naming the file).
  void wait();
  /// A commit submitted and not yet waited for.
  bool pending() const { return running_.valid(); }

 private:
  std::future<void> running_;
};

}  // namespace banyan::io
