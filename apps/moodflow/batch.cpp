// `moodflow batch GRAPH --inputs ... --out DIR`: one replay run of GRAPH per take, N at a time, each a child process
// (`moodflow run GRAPH --arg input=TAKE --arg out=DIR/<take>.partial-HOST-PID --report ...`, in its own process
// group, its output in DIR/.batch/logs/<take>.log), so that a take that crashes or hangs fails alone. A run that
// succeeds is renamed to DIR/<take>/; the state of every take lives on DIR (batch_store.hpp), so a rerun, or any
// number of processes on any machines sharing DIR (Slurm array tasks, Kubernetes pods: --chunk), agree on what is
// done. A rerun skips what is done and, unless --retry, what failed.
//
// Signals: the first Ctrl-C starts no new take and lets the running ones finish; a second stops them (they drain and
// close, as `moodflow run` does on Ctrl-C; their outputs are discarded and they run again next time); a third kills
// them. SIGTERM (scancel, a pod's eviction) stops the running ones at once. DIR/batch.csv is true in every case.
// Exit: 0 every take of the batch done; 1 a take failed (named); 2 bad arguments (nothing run); 128 + signal.
#include <fcntl.h>
#include <fmt/format.h>
#include <fmt/ranges.h>
#include <signal.h>
#include <sched.h>
#include <sys/prctl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <csignal>
#include <cstring>
#include <deque>
#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <thread>

#include "batch_slurm.hpp"
#include "batch_store.hpp"
#include "batch_takes.hpp"
#include "commands.hpp"
#include "progress.hpp"

namespace moodflow::app {
namespace {

namespace fs = std::filesystem;
using namespace batch;
using Clock = std::chrono::steady_clock;

std::atomic<int> g_stop{0};         // 0 run, 1 start no more, 2 stop the running ones, 3 kill them
std::atomic<int> g_last_signal{0};

void on_batch_signal(int sig) {
  g_last_signal.store(sig);
  if (sig == SIGTERM) {
    if (g_stop.load() < 2) g_stop.store(2);
    else g_stop.store(3);
    return;
  }
  g_stop.store(std::min(g_stop.load() + 1, 3));
}

void install_batch_signals() {
  install_stop_handler(on_batch_signal);
  std::signal(SIGPIPE, SIG_IGN);
  std::signal(SIGCHLD, SIG_DFL);  // inherited as ignored, the runs would be reaped before the batch could ask
}

int usage_error(const std::string& m) {
  fmt::print(stderr, "moodflow batch: {}\n", m);
  return 2;
}

// The take's graph arguments: input, out, its LIST columns, then the command line's --arg.
GraphOptions take_options(const BatchArgs& a, const Take& t, const fs::path& out) {
  GraphOptions o;
  o.args.push_back("input=" + t.input);
  o.args.push_back("out=" + out.string());
  for (const auto& [k, v] : t.args) o.args.push_back(k + "=" + v);
  for (const auto& x : a.opts.args) o.args.push_back(x);
  o.sets = a.opts.sets;
  return o;
}

// Every take's graph loads with its arguments (nothing opened): an unknown argument or a bad value stops the batch
// before anything runs. The first take's warnings are printed once.
bool validate(const BatchArgs& a, const std::vector<Take>& takes, const Store& store, Graph* first) {
  for (const auto& x : a.opts.args) {
    const std::string name = x.substr(0, x.find('='));
    if (name == "input" || name == "out") {
      fmt::print(stderr, "moodflow batch: --arg {}: batch gives every take its own `{}`\n", name, name);
      return false;
    }
  }
  int bad = 0;
  for (std::size_t i = 0; i < takes.size(); ++i) {
    std::string d;
    auto g = load(a.graph, take_options(a, takes[i], store.take_dir(takes[i].name)), d);
    if (g && i == 0) {
      std::fputs(d.c_str(), stderr);
      if (first) *first = std::move(*g);
      continue;
    }
    if (g) continue;
    fmt::print(stderr, "moodflow batch: take {} ({}):\n{}", takes[i].name, takes[i].input, d);
    if (d.find("argument 'input'") != std::string::npos || d.find("argument 'out'") != std::string::npos) {
      fmt::print(stderr, "moodflow batch: {} must declare the graph arguments `input` (the take's file) and `out` (its output "
                         "folder) in [args], as graphs/batch_track.toml does\n", a.graph);
      return false;
    }
    if (i == 0 || ++bad >= 5) {  // the first take's: the graph or the command line, for every take
      if (i > 0) fmt::print(stderr, "moodflow batch: (stopping at 5 takes whose graph does not load)\n");
      return false;
    }
  }
  return bad == 0;
}

std::string self_exe() {
  std::error_code ec;
  fs::path p = fs::read_symlink("/proc/self/exe", ec);
  return ec ? std::string("moodflow") : p.string();
}

// The last line of the run's log that says "error" (else its last line): the take's error when the run wrote no
// report.
std::string last_error_line(const fs::path& log) {
  std::ifstream f(log);
  std::string line, last, last_error;
  while (std::getline(f, line)) {
    if (line.find_first_not_of(" \t\r") == std::string::npos) continue;
    last = line;
    if (line.find("error") != std::string::npos) last_error = line;
  }
  return !last_error.empty() ? last_error : last;
}

struct Running {
  Take take;
  pid_t pid = -1;
  TakeLock lock;
  fs::path partial;
  Clock::time_point start;
  int signalled = 0;  // the last stop level sent to it
  bool timed_out = false;
};

struct Tally {
  std::size_t done = 0, failed = 0, interrupted = 0;
  std::size_t running_elsewhere = 0, ended_elsewhere = 0;  // found locked; found ended when this process got the lock
  std::vector<std::string> failed_names;
};

class Batch {
 public:
  Batch(const BatchArgs& a, const Store& store, std::vector<Take> summary_list)
      : a_(a), store_(store), list_(std::move(summary_list)), exe_(self_exe()) {}

  // Runs `todo`, `jobs` at a time.
  void run(std::deque<Take> todo, int jobs);
  const Tally& tally() const { return tally_; }
  Result<std::vector<Record>> summary() { return store_.write_summary(list_); }

 private:
  bool start(const Take& t);
  // A take that could not be started: failed, recorded, said. Returns false (start's "not started").
  bool fail_start(const Take& t, std::string error);
  void finish(Running& r, int wstatus);
  void say(const std::string& line);
  void signal_running();

  const BatchArgs& a_;
  const Store& store_;
  std::vector<Take> list_;
  std::string exe_;
  std::vector<Running> running_;
  Tally tally_;
  std::unique_ptr<Progress> bar_;
  Clock::time_point last_summary_{};
};

void Batch::say(const std::string& line) {
  if (bar_) bar_->clear_line();
  fmt::print("{}\n", line);
  std::fflush(stdout);
}

bool Batch::fail_start(const Take& t, std::string error) {
  Record f;
  f.state = State::kFailed;
  f.exit_code = 1;
  f.error = std::move(error);
  (void)store_.write_record(t.name, f);
  ++tally_.failed;
  tally_.failed_names.push_back(t.name);
  say(fmt::format("FAILED   {}: {}", t.name, f.error));
  return false;
}

bool Batch::start(const Take& t) {
  std::string why;
  auto lock = store_.try_lock(t.name, &why);
  if (!lock) {
    say(fmt::format("skip     {}: {}", t.name, why));
    ++tally_.running_elsewhere;
    return false;
  }
  // Under the lock, again: another process may have finished it since the batch looked.
  const Record now = store_.read(t.name);
  if (now.state == State::kDone || (now.state == State::kFailed && !a_.retry)) {
    ++tally_.ended_elsewhere;
    if (now.state == State::kFailed) tally_.failed_names.push_back(t.name);
    return false;
  }
  store_.clear_leftovers(t.name);
  Running r{t, -1, std::move(*lock), store_.partial_dir(t.name), Clock::now()};
  // The record names the partial folder before it exists, so that whoever finds this take lost can remove it.
  Record rec;
  rec.state = State::kRunning;
  rec.host = host_name();
  rec.pid = ::getpid();
  rec.partial = r.partial.string();
  std::error_code ec;
  Status recorded = store_.write_record(t.name, rec);
  if (recorded.is_ok()) fs::create_directories(r.partial, ec);
  if (!recorded.is_ok() || ec) {
    return fail_start(t, !recorded.is_ok() ? recorded.message() : fmt::format("{}: cannot create: {}", r.partial.string(), ec.message()));
  }
  fs::remove(store_.report_path(t.name), ec);

  std::vector<std::string> argv = {exe_, "run", a_.graph};
  for (const auto& x : take_options(a_, t, r.partial).args) argv.insert(argv.end(), {"--arg", x});
  for (const auto& x : a_.opts.sets) argv.insert(argv.end(), {"--set", x});
  argv.insert(argv.end(), {"--report", store_.report_path(t.name).string()});
  if (a_.threads > 0) argv.insert(argv.end(), {"--threads", std::to_string(a_.threads)});
  std::vector<char*> cargv;
  for (auto& s : argv) cargv.push_back(s.data());
  cargv.push_back(nullptr);

  const std::string log = store_.log_path(t.name).string();
  const pid_t parent = ::getpid();
  const int lock_fd = r.lock.fd();
  // Signals wait until the child has its own handlers (the batch's would swallow a stop meant for the run).
  sigset_t stops, before;
  sigemptyset(&stops);
  sigaddset(&stops, SIGINT);
  sigaddset(&stops, SIGTERM);
  sigprocmask(SIG_BLOCK, &stops, &before);
  const pid_t pid = ::fork();
  if (pid == 0) {
    // The run: its own process group (a Ctrl-C at the terminal reaches the batch only, which decides what the runs
    // get), stopped like a Ctrl-C if the batch dies (kill -9 included), default signals, output to its log, and the
    // take's lock kept open until it exits (so the take is not found lost while its run is still closing).
    ::setpgid(0, 0);
    ::prctl(PR_SET_PDEATHSIG, SIGTERM);
    for (int sig : {SIGINT, SIGTERM, SIGPIPE, SIGXFSZ, SIGCHLD}) std::signal(sig, SIG_DFL);
    sigset_t none;
    sigemptyset(&none);
    sigprocmask(SIG_SETMASK, &none, nullptr);
    if (::getppid() != parent) _exit(128 + SIGTERM);
    ::fcntl(lock_fd, F_SETFD, 0);
    const int in = ::open("/dev/null", O_RDONLY);
    const int out = ::open(log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    if (in < 0 || out < 0) _exit(126);
    ::dup2(in, 0);
    ::dup2(out, 1);
    ::dup2(out, 2);
    // This binary itself, even if the file was replaced (rebuilt) since the batch started.
    ::execv("/proc/self/exe", cargv.data());
    dprintf(2, "moodflow batch: error: cannot run %s: %s\n", exe_.c_str(), std::strerror(errno));
    _exit(127);
  }
  sigprocmask(SIG_SETMASK, &before, nullptr);
  const int rc = pid < 0 ? errno : 0;
  r.pid = pid;
  if (pid > 0) ::setpgid(pid, pid);  // also from here, so that a signal right after the fork reaches its group
  if (rc != 0) {
    fs::remove_all(r.partial, ec);
    return fail_start(t, fmt::format("cannot start {}: {}", exe_, std::strerror(rc)));
  }
  running_.push_back(std::move(r));
  return true;
}

void Batch::finish(Running& r, int wstatus) {
  const double seconds = std::chrono::duration<double>(Clock::now() - r.start).count();
  Record rec;
  rec.seconds = seconds;
  rec.host = host_name();
  rec.pid = ::getpid();
  rec.finished = utc_now();
  rec.exit_code = WIFEXITED(wstatus) ? WEXITSTATUS(wstatus) : 128 + WTERMSIG(wstatus);
  bool report_interrupted = false;
  std::string report_error;
  {
    std::ifstream f(store_.report_path(r.take.name));
    if (f) {
      try {
        const auto j = nlohmann::json::parse(f);
        if (j.contains("frames") && j["frames"].is_number()) rec.frames = j["frames"].get<long long>();
        report_interrupted = j.value("interrupted", false);
        if (j.contains("errors") && !j["errors"].empty()) report_error = j["errors"][0].get<std::string>();
      } catch (const nlohmann::json::exception&) {
      }
    }
  }
  std::error_code ec;
  if (rec.exit_code == 0 && !report_interrupted) {
    rec.state = State::kDone;
    if (Status s = store_.publish(r.take, r.partial, rec, a_.graph); !s.is_ok()) {
      rec.state = State::kFailed;
      rec.exit_code = 1;
      rec.error = s.message();
    }
  } else if (!r.timed_out && rec.exit_code != 1 && (report_interrupted || r.signalled >= 2 || g_stop.load() >= 2 ||
                                                    (WIFSIGNALED(wstatus) && (WTERMSIG(wstatus) == SIGTERM || WTERMSIG(wstatus) == SIGINT)))) {
    rec.state = State::kInterrupted;
    rec.error = "stopped before the end; runs again next time";
  } else {
    rec.state = State::kFailed;
    if (r.timed_out) {
      rec.error = fmt::format("timed out after {:g} s (--timeout)", a_.timeout_s);
    } else if (!report_error.empty()) {
      rec.error = report_error;
    } else if (WIFSIGNALED(wstatus)) {
      rec.error = fmt::format("killed by signal {} ({})", WTERMSIG(wstatus), strsignal(WTERMSIG(wstatus)));
      if (std::string l = last_error_line(store_.log_path(r.take.name)); !l.empty()) rec.error += "; last said: " + l;
    } else {
      rec.error = last_error_line(store_.log_path(r.take.name));
      if (rec.error.empty()) rec.error = fmt::format("exit code {}", rec.exit_code);
    }
  }
  if (rec.state == State::kDone) {
    ++tally_.done;
    say(fmt::format("done     {}  {} frames  {:.1f} s", r.take.name, rec.frames ? std::to_string(*rec.frames) : "?", seconds));
    return;
  }
  if (rec.state == State::kFailed) {
    // What it wrote up to its error stays, beside the outputs (valid up to there: sinks flush on error).
    fs::rename(r.partial, store_.failed_dir(r.take.name), ec);
    ++tally_.failed;
    tally_.failed_names.push_back(r.take.name);
    say(fmt::format("FAILED   {}: {} (log: {})", r.take.name, rec.error, store_.log_path(r.take.name).string()));
  } else {
    fs::remove_all(r.partial, ec);
    ++tally_.interrupted;
    say(fmt::format("stopped  {}", r.take.name));
  }
  if (Status s = store_.write_record(r.take.name, rec); !s.is_ok()) say(fmt::format("moodflow batch: {}", s.message()));
}

void Batch::signal_running() {
  const int level = g_stop.load();
  for (auto& r : running_) {
    if (r.signalled >= level || level < 2) continue;
    // Level 2: as a Ctrl-C to `moodflow run` (it drains and closes); SIGTERM passed on as SIGTERM. Level 3: at once.
    const int sig = level >= 3 ? SIGKILL : g_last_signal.load() == SIGTERM ? SIGTERM : SIGINT;
    ::kill(-r.pid, sig);
    r.signalled = level;
  }
}

void Batch::run(std::deque<Take> todo, int jobs) {
  const std::size_t total = todo.size();
  bar_ = std::make_unique<Progress>("batch", total);
  if (!bar_->enabled()) bar_.reset();
  int announced = 0;
  // A chunk's process (an array task, a pod) writes the summary only when it ends: with thousands of them on a
  // shared folder, each rewriting it as it goes would be the folder's main load.
  const bool periodic = a_.chunk.empty();
  if (periodic) (void)store_.write_summary(list_);
  while (!todo.empty() || !running_.empty()) {
    const int stop = g_stop.load();
    if (stop > announced) {
      announced = stop;
      say(stop == 1 ? fmt::format("moodflow batch: stopping: no new takes; {} running finish (Ctrl-C again stops them)", running_.size())
          : stop == 2 ? fmt::format("moodflow batch: stopping the {} running takes (they close their outputs; again: kill them)", running_.size())
                      : std::string("moodflow batch: killing the running takes"));
    }
    if (stop >= 1) todo.clear();
    signal_running();
    while (g_stop.load() == 0 && !todo.empty() && static_cast<int>(running_.size()) < jobs) {
      Take t = std::move(todo.front());
      todo.pop_front();
      start(t);
    }
    // Reap what ended.
    for (std::size_t i = 0; i < running_.size();) {
      int ws = 0;
      const pid_t p = ::waitpid(running_[i].pid, &ws, WNOHANG);
      if (p == running_[i].pid || (p < 0 && errno == ECHILD)) {  // ECHILD: reaped by someone else; no status
        if (p < 0) ws = (128 + 1) << 8;
        finish(running_[i], ws);
        running_.erase(running_.begin() + static_cast<std::ptrdiff_t>(i));
        continue;
      }
      Running& r = running_[i];
      const double age = std::chrono::duration<double>(Clock::now() - r.start).count();
      if (a_.timeout_s > 0 && age > a_.timeout_s && !r.timed_out) {
        r.timed_out = true;
        ::kill(-r.pid, SIGINT);
      } else if (r.timed_out && age > a_.timeout_s + 10) {
        ::kill(-r.pid, SIGKILL);
      }
      ++i;
    }
    const std::size_t finished = tally_.done + tally_.failed + tally_.interrupted + tally_.running_elsewhere + tally_.ended_elsewhere;
    if (bar_) {
      bar_->set_label(tally_.failed ? fmt::format("batch ({} failed)", tally_.failed) : std::string("batch"));
      bar_->update(finished);
    }
    if (periodic && Clock::now() - last_summary_ > std::chrono::seconds(5)) {
      (void)store_.write_summary(list_);
      last_summary_ = Clock::now();
    }
    if (!running_.empty() || !todo.empty()) std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  if (bar_) bar_->finish();
}

}  // namespace

int cmd_batch(const BatchArgs& a) {
  install_batch_signals();
  std::error_code ec;
  if (!fs::is_regular_file(a.graph, ec)) return usage_error(fmt::format("{}: no such graph file", a.graph));
  auto takes = collect_takes(a.inputs);
  if (!takes) return usage_error(takes.status().message());
  std::optional<std::pair<int, int>> chunk;
  if (!a.chunk.empty()) {
    auto c = parse_chunk(a.chunk);
    if (!c) return usage_error(c.status().message());
    chunk = *c;
  }
  const Store store(fs::path(a.out).lexically_normal());
  // What this process runs: its chunk, or every take.
  const std::vector<Take> mine = chunk ? chunk_of(*takes, chunk->first, chunk->second) : *takes;
  Graph first;
  if (!a.summarize) {  // the summary reads states only: no graph needed
    if (!validate(a, mine, store, &first)) return 2;
    if (!mine.empty() && first.mode != RunMode::kReplay) {
      fmt::print(stderr, "moodflow batch: warning: {} is in {} mode; batch runs are meant for replay (--set mode=replay)\n", a.graph,
                 to_string(first.mode));
    }
  }
  if (g_stop.load() > 0) return 128 + g_last_signal.load();  // Ctrl-C while checking: nothing created, nothing submitted
  if (Status s = store.init(); !s.is_ok()) return usage_error(s.message());

  // The batch's list: this one, unless this process runs a chunk of a list already planned.
  std::vector<Take> list = *takes;
  if (!chunk) {
    if (Status s = write_takes_csv(list, store.list_path().string()); !s.is_ok()) return usage_error(s.message());
  } else if (fs::is_regular_file(store.list_path(), ec)) {
    if (auto planned = collect_takes({store.list_path().string()})) list = std::move(*planned);
  }
  if (a.plan) {
    fmt::print("planned {} takes: {}\n", list.size(), store.list_path().string());
    return 0;
  }

  // What this process runs, and what it leaves.
  std::deque<Take> todo;
  std::size_t already = 0, failed_before = 0, elsewhere = 0;
  std::vector<std::string> failed_names;
  for (const Take& t : mine) {
    const Record r = store.read(t.name);
    if (r.state == State::kDone) {
      ++already;
    } else if (r.state == State::kFailed && !a.retry) {
      ++failed_before;
      failed_names.push_back(t.name);
    } else if (r.state == State::kRunning) {
      ++elsewhere;
    } else {
      todo.push_back(t);
    }
  }
  if (a.summarize) {
    auto recs = store.write_summary(list);
    if (!recs) return usage_error(recs.status().message());
    std::map<State, std::size_t> n;
    for (const auto& r : *recs) ++n[r.state];
    fmt::print("{}: {} takes: {} done, {} failed, {} interrupted, {} lost, {} running, {} pending\n", store.summary_path().string(),
               recs->size(), n[State::kDone], n[State::kFailed], n[State::kInterrupted], n[State::kLost], n[State::kRunning],
               n[State::kPending]);
    return n[State::kDone] == recs->size() ? 0 : 1;
  }
  if (a.slurm) {
    // A run keeps about one CPU busy (bench/results/batch.md: two at once on two cores take half the time of one),
    // so a task gets one CPU per run it makes at once.
    if (g_stop.load() > 0) return 128 + g_last_signal.load();
    BatchArgs task = a;
    task.jobs = a.jobs > 0 ? a.jobs : 1;
    SlurmOptions so{a.partition, a.time_limit, a.max_parallel, a.per_task, a.cpus_per_task > 0 ? a.cpus_per_task : task.jobs, a.dry_run};
    return submit_slurm(task, so, store, list, std::vector<Take>(todo.begin(), todo.end()));
  }

  int jobs = a.jobs;
  if (jobs <= 0) {  // one per CPU this process may use (its affinity: a Slurm task's or a container's CPUs)
    cpu_set_t set;
    jobs = sched_getaffinity(0, sizeof set, &set) == 0 ? std::max(1, CPU_COUNT(&set)) : 1;
  }
  fmt::print("moodflow batch: {} take{}{}: {} to run, {} done already{}{}; {} at a time -> {}\n", mine.size(), mine.size() == 1 ? "" : "s",
             chunk ? fmt::format(" (chunk {} of {})", chunk->first, chunk->second) : "", todo.size(), already,
             failed_before ? fmt::format(", {} failed before (--retry runs them)", failed_before) : "",
             elsewhere ? fmt::format(", {} running elsewhere", elsewhere) : "", jobs, store.out().string());
  std::fflush(stdout);
  Batch b(a, store, list);
  b.run(std::move(todo), jobs);
  auto recs = b.summary();
  if (!recs) fmt::print(stderr, "moodflow batch: {}\n", recs.status().message());
  const Tally& t = b.tally();
  const std::size_t other = t.running_elsewhere + elsewhere;
  fmt::print("moodflow batch: {} done{}, {} failed, {} stopped{}; summary {}\n", t.done,
             already + t.ended_elsewhere ? fmt::format(" (+{} earlier or elsewhere)", already + t.ended_elsewhere) : "",
             t.failed + failed_before, t.interrupted, other ? fmt::format(", {} running in another process", other) : "",
             store.summary_path().string());
  failed_names.insert(failed_names.begin(), t.failed_names.begin(), t.failed_names.end());
  if (g_stop.load() > 0) return 128 + g_last_signal.load();
  if (!failed_names.empty()) {
    fmt::print(stderr, "moodflow batch: failed: {}{}\n", fmt::join(failed_names.begin(), failed_names.begin() + std::min<std::ptrdiff_t>(10, failed_names.size()), ", "),
               failed_names.size() > 10 ? fmt::format(" and {} more", failed_names.size() - 10) : "");
    return 1;
  }
  if (other > 0) {  // not done by this process, nor known to be done: say so (a retried task must not pass for done)
    fmt::print(stderr, "moodflow batch: {} take{} still running in another process: not done here\n", other, other == 1 ? " is" : "s are");
    return 1;
  }
  return 0;
}

}  // namespace moodflow::app
