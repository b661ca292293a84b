// The state of a batch's takes on its output folder (see batch_store.hpp).
#include "batch_store.hpp"

#include "common/binary_file.hpp"

#include <fcntl.h>
#include <fmt/format.h>
#include <unistd.h>

#include <array>
#include <cerrno>
#include <cstring>
#include <chrono>
#include <ctime>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

namespace moodflow::app::batch {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

constexpr std::array<std::string_view, 6> kStateNames = {"pending", "running", "done", "failed", "interrupted", "lost"};

State state_from(std::string_view s) {
  for (std::size_t i = 0; i < kStateNames.size(); ++i) {
    if (kStateNames[i] == s) return static_cast<State>(i);
  }
  return State::kPending;
}

json to_json(const Record& r) {
  json j = {{"status", to_string(r.state)}, {"exit_code", r.exit_code}, {"seconds", r.seconds}, {"error", r.error},
            {"host", r.host}, {"pid", r.pid}, {"partial", r.partial}, {"finished", r.finished}};
  j["frames"] = r.frames ? json(*r.frames) : json();
  return j;
}

Record from_json(const json& j) {
  Record r;
  r.state = state_from(j.value("status", "pending"));
  r.exit_code = j.value("exit_code", -1);
  if (j.contains("frames") && j["frames"].is_number()) r.frames = j["frames"].get<long long>();
  r.seconds = j.value("seconds", 0.0);
  r.error = j.value("error", "");
  r.host = j.value("host", "");
  r.pid = j.value("pid", 0LL);
  r.partial = j.value("partial", "");
  r.finished = j.value("finished", "");
  return r;
}

std::optional<json> read_json(const fs::path& p) {
  std::ifstream f(p);
  if (!f) return std::nullopt;
  try {
    return json::parse(f);
  } catch (const json::exception&) {
    return std::nullopt;
  }
}

fs::path manifest_path(const fs::path& dir) { return dir / ".moodflow-take.json"; }

// Open file description locks (fcntl F_OFD_SETLK on the whole file): like flock, they belong to the open file
// description, so a forked run that keeps the descriptor keeps the lock, and they go when the last descriptor
// closes, however the process ends; unlike flock, F_OFD_GETLK asks without taking, and NFS carries them to the server
// as byte-range locks (flock over NFS is emulated with those anyway).
struct flock whole_file(short type) {
  struct flock l {};
  l.l_type = type;
  l.l_whence = SEEK_SET;
  l.l_start = 0;
  l.l_len = 0;  // to the end, however long
  return l;
}

int open_lock_file(const fs::path& path, std::string* why) {
  const int fd = ::open(path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
  if (fd < 0 && why) *why = fmt::format("{}: cannot open: {}", path.string(), std::strerror(errno));
  return fd;
}

}  // namespace

std::string_view to_string(State s) noexcept { return kStateNames[static_cast<std::size_t>(s)]; }

TakeLock& TakeLock::operator=(TakeLock&& o) noexcept {
  if (this != &o) {
    if (fd_ >= 0) ::close(fd_);
    fd_ = o.fd_;
    o.fd_ = -1;
  }
  return *this;
}

TakeLock::~TakeLock() {
  if (fd_ >= 0) ::close(fd_);  // closing the last descriptor (this one, or a run's copy) releases the lock
}

std::string host_name() {
  char buf[256] = {};
  if (gethostname(buf, sizeof buf - 1) != 0) return "localhost";
  return buf;
}

std::string utc_now() {
  const std::time_t t = std::chrono::system_clock::to_time_t(std::chrono::system_clock::now());
  std::tm tm{};
  gmtime_r(&t, &tm);
  char buf[32];
  std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%SZ", &tm);
  return buf;
}

Status write_atomically(const fs::path& path, std::string_view text) {
  return write_file_atomically(path.string(), text, path.string() + ": ");
}

Status Store::init() const {
  std::error_code ec;
  for (const fs::path& d : {out_, meta(), meta() / "records", meta() / "locks", meta() / "logs", meta() / "runs"}) {
    fs::create_directories(d, ec);
    if (ec) return io_error(fmt::format("{}: cannot create: {}", d.string(), ec.message()));
  }
  return Status::ok();
}

fs::path Store::partial_dir(const std::string& take) const {
  return out_ / fmt::format("{}.partial-{}-{}", take, host_name(), ::getpid());
}

std::optional<TakeLock> Store::try_lock(const std::string& take, std::string* why) const {
  const fs::path p = meta() / "locks" / (take + ".lock");
  const int fd = open_lock_file(p, why);
  if (fd < 0) return std::nullopt;
  struct flock l = whole_file(F_WRLCK);
  if (::fcntl(fd, F_OFD_SETLK, &l) != 0) {
    if (why) *why = errno == EAGAIN || errno == EACCES ? "running in another process" : fmt::format("{}: cannot lock: {}", p.string(), std::strerror(errno));
    ::close(fd);
    return std::nullopt;
  }
  return TakeLock(fd);
}

bool Store::locked(const std::string& take) const {
  const fs::path p = meta() / "locks" / (take + ".lock");
  const int fd = ::open(p.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) return false;  // never locked
  // Asks without taking. A lock held through another open file description conflicts, this process's own included.
  struct flock l = whole_file(F_WRLCK);
  const bool held = ::fcntl(fd, F_OFD_GETLK, &l) == 0 && l.l_type != F_UNLCK;
  ::close(fd);
  return held;
}

Record Store::read(const std::string& take) const {
  if (auto m = read_json(manifest_path(take_dir(take))); m && m->value("status", "") == "done") return from_json(*m);
  auto j = read_json(meta() / "records" / (take + ".json"));
  if (!j) return {};
  Record r = from_json(*j);
  if (r.state == State::kRunning && !locked(take)) {
    r.state = State::kLost;
    r.error = fmt::format("the process running it (pid {} on {}) ended without a word: killed?", r.pid, r.host);
  }
  return r;
}

Status Store::write_record(const std::string& take, const Record& r) const {
  return write_atomically(meta() / "records" / (take + ".json"), to_json(r).dump(2) + "\n");
}

void Store::remove_record(const std::string& take) const {
  std::error_code ec;
  fs::remove(meta() / "records" / (take + ".json"), ec);
}

void Store::clear_leftovers(const std::string& take) const {
  std::error_code ec;
  fs::remove_all(failed_dir(take), ec);
  if (auto j = read_json(meta() / "records" / (take + ".json"))) {
    const std::string partial = j->value("partial", "");
    // Only a folder of this take beside the outputs: a record is data, not a licence to delete anything it names.
    if (!partial.empty() && fs::path(partial).parent_path() == out_ && fs::path(partial).filename().string().rfind(take + ".partial-", 0) == 0) {
      fs::remove_all(partial, ec);
    }
  }
  // A publish killed between its two renames leaves DIR/<take>.old-HOST-PID, the previous output: DIR/<take> is the
  // new one if it is there, else the old one goes back.
  const std::string old_prefix = take + ".old-";
  for (fs::directory_iterator it(out_, ec), end; !ec && it != end; it.increment(ec)) {
    const std::string name = it->path().filename().string();
    if (name.rfind(old_prefix, 0) != 0) continue;
    std::error_code e2;
    if (fs::exists(take_dir(take), e2)) fs::remove_all(it->path(), e2);
    else fs::rename(it->path(), take_dir(take), e2);
  }
}

namespace {

// fsync of a file or folder (by path); false when it cannot be opened or synced.
bool sync_path(const fs::path& p, bool dir) {
  const int fd = ::open(p.c_str(), (dir ? O_RDONLY | O_DIRECTORY : O_RDONLY) | O_CLOEXEC);
  if (fd < 0) return false;
  const bool ok = ::fsync(fd) == 0;
  ::close(fd);
  return ok;
}

}  // namespace

Status Store::publish(const Take& take, const fs::path& partial, const Record& r, const std::string& graph) const {
  json j = to_json(r);
  j["take"] = take.name;
  j["input"] = take.input;
  j["graph"] = graph;
  json args = json::object();
  for (const auto& [k, v] : take.args) args[k] = v;
  j["args"] = args;
  const fs::path dst = take_dir(take.name);
  std::error_code ec;
  if (fs::exists(dst, ec) && !fs::exists(manifest_path(dst), ec)) {
    return io_error(fmt::format("{} is there and is not a batch's output (no {}): move it away, then --retry", dst.string(),
                                manifest_path(dst).filename().string()));
  }
  if (Status s = write_atomically(manifest_path(partial), j.dump(2) + "\n"); !s.is_ok()) return s;
  // On disk before the folder says complete: the run's files, the manifest, the folder (a crash after the rename
  // must not leave a complete-looking take with truncated files).
  for (fs::recursive_directory_iterator it(partial, ec), end; !ec && it != end; it.increment(ec)) {
    if (it->is_regular_file(ec)) sync_path(it->path(), false);
  }
  sync_path(partial, true);
  const fs::path old = dst.string() + fmt::format(".old-{}-{}", host_name(), ::getpid());
  if (fs::exists(dst, ec)) fs::rename(dst, old, ec);
  if (ec) return io_error(fmt::format("{}: cannot replace: {}", dst.string(), ec.message()));
  fs::rename(partial, dst, ec);
  if (ec) {
    const std::string why = ec.message();
    std::error_code back;
    if (fs::exists(old, back)) fs::rename(old, dst, back);
    return io_error(fmt::format("{}: cannot rename {} to it: {}", dst.string(), partial.string(), why));
  }
  sync_path(out_, true);
  fs::remove_all(old, ec);
  remove_record(take.name);
  return Status::ok();
}

Result<std::vector<Record>> Store::write_summary(const std::vector<Take>& takes) const {
  // One writer at a time across processes (the tasks of an array finish together); a reader sees the old file or the
  // new one, never a mix.
  const int fd = ::open((meta() / "summary.lock").c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
  if (fd < 0) return io_error(fmt::format("{}: cannot open: {}", (meta() / "summary.lock").string(), std::strerror(errno)));
  struct flock l = whole_file(F_WRLCK);
  while (::fcntl(fd, F_OFD_SETLKW, &l) != 0 && errno == EINTR) {
  }
  std::vector<Record> out;
  std::string text = csv_line({"take", "input", "status", "exit_code", "frames", "seconds", "error"}) + "\n";
  for (const Take& t : takes) {
    Record r = read(t.name);
    text += csv_line({t.name, t.input, std::string(to_string(r.state)), r.exit_code >= 0 ? std::to_string(r.exit_code) : "",
                      r.frames ? std::to_string(*r.frames) : "", r.state == State::kDone || r.exit_code >= 0 ? fmt::format("{:.2f}", r.seconds) : "",
                      r.error}) +
            "\n";
    out.push_back(std::move(r));
  }
  Status s = write_atomically(summary_path(), text);
  ::close(fd);
  if (!s.is_ok()) return s;
  return out;
}

}  // namespace moodflow::app::batch
