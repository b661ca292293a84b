// A batch as a Slurm job array (see batch_slurm.hpp).
#include "batch_slurm.hpp"

#include <fmt/format.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <filesystem>

extern char** environ;

namespace moodflow::app::batch {
namespace {

namespace fs = std::filesystem;

// Slurm's default MaxArraySize is 1001: at most 1000 tasks (0..999), more takes per task beyond that.
constexpr int kMaxArrayTasks = 1000;

std::string abs_path(const std::string& p) {
  std::error_code ec;
  const fs::path a = fs::absolute(p, ec);
  return ec ? p : a.lexically_normal().string();
}

// Runs argv (PATH searched) and returns its exit code and what it printed on stdout; stderr passes through.
std::pair<int, std::string> run_capture(const std::vector<std::string>& argv) {
  int fds[2];
  if (pipe(fds) != 0) return {-1, ""};
  posix_spawn_file_actions_t fa;
  posix_spawn_file_actions_init(&fa);
  posix_spawn_file_actions_adddup2(&fa, fds[1], 1);
  posix_spawn_file_actions_addclose(&fa, fds[0]);
  std::vector<std::string> copy = argv;
  std::vector<char*> c;
  for (auto& s : copy) c.push_back(s.data());
  c.push_back(nullptr);
  pid_t pid = -1;
  const int rc = posix_spawnp(&pid, c[0], &fa, nullptr, c.data(), environ);
  posix_spawn_file_actions_destroy(&fa);
  ::close(fds[1]);
  std::string out;
  if (rc == 0) {
    char buf[4096];
    ssize_t n;
    while ((n = ::read(fds[0], buf, sizeof buf)) > 0 || (n < 0 && errno == EINTR)) {
      if (n > 0) out.append(buf, static_cast<std::size_t>(n));
    }
  }
  ::close(fds[0]);
  if (rc != 0) return {rc == ENOENT ? 127 : 126, ""};
  int ws = 0;
  while (::waitpid(pid, &ws, 0) < 0 && errno == EINTR) {
  }
  return {WIFEXITED(ws) ? WEXITSTATUS(ws) : 128 + WTERMSIG(ws), out};
}

// "1234" from sbatch --parsable's "1234" or "1234;cluster".
std::string job_id(const std::string& parsable) {
  std::string id = parsable.substr(0, parsable.find_first_of(";\n"));
  return id;
}

}  // namespace

std::string shell_quote(const std::string& s) {
  if (!s.empty() && s.find_first_not_of("ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789_-./=:,+@%") == std::string::npos) return s;
  std::string out = "'";
  for (char c : s) {
    if (c == '\'') out += "'\\''";
    else out += c;
  }
  return out + "'";
}

std::string slurm_array_script(const BatchArgs& a, const SlurmOptions& o, const std::string& exe, const std::string& cwd,
                               const std::string& takes_csv, const std::string& log_dir, int chunks) {
  std::string s = "#!/bin/bash\n";
  s += "# moodflow batch as a Slurm job array, written by `moodflow batch --slurm`: one task per chunk of takes, each\n"
       "# running `moodflow batch` on its chunk (done takes skipped, each take locked while it runs, DIR/batch.csv kept).\n"
       "# Resubmit with the same `moodflow batch ... --slurm` command to finish what did not finish.\n";
  s += "#SBATCH --job-name=moodflow-batch\n";
  s += fmt::format("#SBATCH --array=0-{}{}\n", chunks - 1, o.max_parallel > 0 ? fmt::format("%{}", o.max_parallel) : "");
  s += fmt::format("#SBATCH --output={}/task-%a.log\n", log_dir);
  s += fmt::format("#SBATCH --chdir={}\n", cwd);
  s += fmt::format("#SBATCH --cpus-per-task={}\n", std::max(1, o.cpus_per_task));
  if (!o.partition.empty()) s += fmt::format("#SBATCH --partition={}\n", o.partition);
  if (!o.time_limit.empty()) s += fmt::format("#SBATCH --time={}\n", o.time_limit);
  s += "set -euo pipefail\n";
  std::vector<std::string> cmd = {exe, "batch", abs_path(a.graph), "--inputs", takes_csv, "--out", abs_path(a.out)};
  cmd.insert(cmd.end(), {"--jobs", std::to_string(a.jobs)});
  if (a.threads > 0) cmd.insert(cmd.end(), {"--threads", std::to_string(a.threads)});
  if (a.retry) cmd.push_back("--retry");
  if (a.timeout_s > 0) cmd.insert(cmd.end(), {"--timeout", fmt::format("{:g}", a.timeout_s)});
  for (const auto& x : a.opts.args) cmd.insert(cmd.end(), {"--arg", x});
  for (const auto& x : a.opts.sets) cmd.insert(cmd.end(), {"--set", x});
  std::string line = "exec";
  for (const auto& w : cmd) line += " " + shell_quote(w);
  line += fmt::format(" --chunk \"${{SLURM_ARRAY_TASK_ID}}/{}\"\n", chunks);
  return s + line;
}

int submit_slurm(const BatchArgs& a, const SlurmOptions& o, const Store& store, const std::vector<Take>& list, const std::vector<Take>& todo) {
  if (todo.empty()) {
    fmt::print("moodflow batch: nothing to submit: every take is done{} ({})\n", a.retry ? "" : " or failed (--retry runs failed ones)",
               store.summary_path().string());
    (void)store.write_summary(list);
    return 0;
  }
  const int per = std::max(o.per_task, static_cast<int>((todo.size() + kMaxArrayTasks - 1) / kMaxArrayTasks));
  const int chunks = static_cast<int>((todo.size() + static_cast<std::size_t>(per) - 1) / static_cast<std::size_t>(per));
  std::string stamp = utc_now();  // 2026-12-17T13:31:13Z -> 20261217T133113Z
  stamp.erase(std::remove_if(stamp.begin(), stamp.end(), [](char c) { return c == '-' || c == ':'; }), stamp.end());
  const fs::path dir = fs::absolute(store.meta() / "slurm" / fmt::format("{}-{}", stamp, ::getpid()));
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec) return fmt::print(stderr, "moodflow batch: {}: cannot create: {}\n", dir.string(), ec.message()), 1;
  const std::string takes_csv = (dir / "takes.csv").string();
  if (Status s = write_takes_csv(todo, takes_csv); !s.is_ok()) return fmt::print(stderr, "moodflow batch: {}\n", s.message()), 1;
  std::error_code cec;
  const std::string exe = fs::read_symlink("/proc/self/exe", cec).string();
  const std::string cwd = fs::current_path().string();
  const fs::path array = dir / "array.sbatch";
  if (Status s = write_atomically(array, slurm_array_script(a, o, exe, cwd, takes_csv, dir.string(), chunks)); !s.is_ok()) {
    return fmt::print(stderr, "moodflow batch: {}\n", s.message()), 1;
  }
  // The summary job: after every task of the array, however they ended.
  std::string summary = "#!/bin/bash\n# The batch's summary (DIR/batch.csv), once every task of the array has ended.\n";
  summary += "#SBATCH --job-name=moodflow-batch-summary\n";
  summary += fmt::format("#SBATCH --output={}/summary.log\n#SBATCH --chdir={}\n", dir.string(), cwd);
  if (!o.partition.empty()) summary += fmt::format("#SBATCH --partition={}\n", o.partition);
  summary += fmt::format("exec {} batch {} --inputs {} --out {} --summarize\n", shell_quote(exe), shell_quote(abs_path(a.graph)),
                         shell_quote((fs::absolute(store.list_path())).string()), shell_quote(abs_path(a.out)));
  const fs::path summary_script = dir / "summary.sbatch";
  if (Status s = write_atomically(summary_script, summary); !s.is_ok()) return fmt::print(stderr, "moodflow batch: {}\n", s.message()), 1;
  fs::permissions(array, fs::perms::owner_exec, fs::perm_options::add, ec);
  fs::permissions(summary_script, fs::perms::owner_exec, fs::perm_options::add, ec);

  fmt::print("moodflow batch: {} take{} in {} array task{} ({} per task{}), scripts in {}\n", todo.size(), todo.size() == 1 ? "" : "s",
             chunks, chunks == 1 ? "" : "s", per,
             o.max_parallel > 0 ? fmt::format(", at most {} at once", o.max_parallel) : "", dir.string());
  if (o.dry_run) {
    fmt::print("dry run: submit with\n  sbatch --parsable {}\n  sbatch --dependency=afterany:JOBID {}\n", array.string(), summary_script.string());
    return 0;
  }
  auto [rc, out] = run_capture({"sbatch", "--parsable", array.string()});
  if (rc == 127) return fmt::print(stderr, "moodflow batch: sbatch: not found (run --slurm where Slurm's commands are)\n"), 1;
  if (rc != 0 || job_id(out).empty()) return fmt::print(stderr, "moodflow batch: sbatch {} failed (exit {})\n", array.string(), rc), 1;
  const std::string id = job_id(out);
  auto [rc2, out2] = run_capture({"sbatch", "--parsable", "--dependency=afterany:" + id, summary_script.string()});
  if (rc2 != 0) fmt::print(stderr, "moodflow batch: warning: the summary job was not submitted (exit {}); `moodflow batch ... --summarize` writes it\n", rc2);
  fmt::print("submitted job array {} ({} task{}); summary job {} writes {} when they end\n", id, chunks,
             chunks == 1 ? "" : "s", rc2 == 0 ? job_id(out2) : std::string("(none)"), store.summary_path().string());
  fmt::print("watch: squeue -j {}   stop: scancel {}   resume: the same command again\n", id, id);
  return 0;
}

}  // namespace moodflow::app::batch
