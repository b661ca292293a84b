// Where `moodflow batch` keeps the state of each take, on the output folder itself so that every process working on
// it (a rerun, the tasks of a Slurm array, the pods of a Kubernetes job, on any node sharing the folder) agrees:
//
//   DIR/<take>/                    the take's outputs, complete: renamed there from DIR/<take>.partial-HOST-PID once
//                                  the graph run succeeded, with DIR/<take>/.moodflow-take.json (what ran, frames, time)
//   DIR/<take>.failed/             what a failed run had written (flushed and valid up to its error)
//   DIR/.batch/takes.csv           the batch's list (take,input,ARG...): the summary's rows
//   DIR/.batch/records/<take>.json a take not complete: running (host, pid), failed or interrupted (exit code, error)
//   DIR/.batch/locks/<take>.lock   locked (an open file description lock, fcntl F_OFD_SETLK) while a process runs the
//                                  take, by the batch and its run: a record that says running but whose lock is free
//                                  was left by processes that died (`lost`)
//   DIR/.batch/logs/<take>.log     the run's output (stdout and stderr)
//   DIR/.batch/runs/<take>.json    the run's report (`moodflow run --report`)
//   DIR/batch.csv                  the summary: take,input,status,exit_code,frames,seconds,error
//
// Every file is written to a temporary name and renamed, so a reader never sees half of one.
#pragma once

#include <filesystem>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "batch_takes.hpp"
#include "moodflow/status.hpp"

namespace moodflow::app::batch {

enum class State { kPending, kRunning, kDone, kFailed, kInterrupted, kLost };
std::string_view to_string(State s) noexcept;

struct Record {
  State state = State::kPending;
  int exit_code = -1;                // -1: none (pending, running, lost)
  std::optional<long long> frames;   // the video frames the run's sources decoded
  double seconds = 0;                // the run's wall time
  std::string error;                 // failed: what went wrong (one line)
  std::string host;                  // running: where
  long long pid = 0;
  std::string partial;               // running: the folder its run writes to
  std::string finished;              // ISO 8601, UTC
};

// A held lock on a take's lock file; released when this descriptor and every copy of it (a run's) are closed, however
// the processes end.
class TakeLock {
 public:
  TakeLock() = default;
  explicit TakeLock(int fd) : fd_(fd) {}
  TakeLock(TakeLock&& o) noexcept : fd_(o.fd_) { o.fd_ = -1; }
  TakeLock& operator=(TakeLock&& o) noexcept;
  TakeLock(const TakeLock&) = delete;
  TakeLock& operator=(const TakeLock&) = delete;
  ~TakeLock();
  bool held() const { return fd_ >= 0; }
  int fd() const { return fd_; }

 private:
  int fd_ = -1;
};

class Store {
 public:
  explicit Store(std::filesystem::path out) : out_(std::move(out)) {}

  // Creates DIR and DIR/.batch/{records,locks,logs,runs}.
  Status init() const;

  const std::filesystem::path& out() const { return out_; }
  std::filesystem::path meta() const { return out_ / ".batch"; }
  std::filesystem::path take_dir(const std::string& take) const { return out_ / take; }
  std::filesystem::path failed_dir(const std::string& take) const { return out_ / (take + ".failed"); }
  // DIR/<take>.partial-HOST-PID, this process's.
  std::filesystem::path partial_dir(const std::string& take) const;
  std::filesystem::path log_path(const std::string& take) const { return meta() / "logs" / (take + ".log"); }
  std::filesystem::path report_path(const std::string& take) const { return meta() / "runs" / (take + ".json"); }
  std::filesystem::path list_path() const { return meta() / "takes.csv"; }
  std::filesystem::path summary_path() const { return out_ / "batch.csv"; }

  // The take's lock, if no other process holds it (nullopt: it is running elsewhere, or the lock file cannot be
  // made: `why`).
  std::optional<TakeLock> try_lock(const std::string& take, std::string* why = nullptr) const;
  // Whether some process holds the take's lock now (this one included).
  bool locked(const std::string& take) const;

  // The take's state as every process sees it: done (its folder and manifest), else its record (running becomes
  // lost when nobody holds its lock), else pending.
  Record read(const std::string& take) const;
  Status write_record(const std::string& take, const Record& r) const;
  void remove_record(const std::string& take) const;
  // Removes what earlier runs of the take left beside DIR/<take>: the partial folder its record names,
  // DIR/<take>.failed, and a DIR/<take>.old-* a publish left when it was killed halfway. Call it holding the lock.
  void clear_leftovers(const std::string& take) const;
  // The take done: its files and manifest (`r` with the take, input and arguments) flushed to disk in `partial`,
  // then `partial` renamed to DIR/<take> (an existing DIR/<take> replaced if it is a batch output: one with a
  // manifest), then its record removed. A DIR/<take> that is not a batch output is left alone: an error.
  Status publish(const Take& take, const std::filesystem::path& partial, const Record& r, const std::string& graph) const;

  // DIR/batch.csv over `takes` (the batch's list), written under a lock shared by every process of the batch.
  // Returns the states, in the order of `takes`.
  Result<std::vector<Record>> write_summary(const std::vector<Take>& takes) const;

 private:
  std::filesystem::path out_;
};

// This machine's name (gethostname), for records and partial folders.
std::string host_name();
// Now, "2026-12-17T13:31:13Z".
std::string utc_now();
// Writes `text` to `path` through a temporary name and a rename (common/binary_file.hpp's, errors naming `path`).
Status write_atomically(const std::filesystem::path& path, std::string_view text);

}  // namespace moodflow::app::batch
