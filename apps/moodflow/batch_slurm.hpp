// `moodflow batch ... --slurm`: the takes still to run as a Slurm job array. Each array task runs
// `moodflow batch GRAPH --inputs DIR/.batch/slurm/<id>/takes.csv --out DIR --chunk $SLURM_ARRAY_TASK_ID/K`, so the
// rules of a local batch hold on the cluster too (skip what is done, the take locks, the summary); a last job,
// dependent on the array (afterany), writes DIR/batch.csv once every task has ended, however it ended.
#pragma once

#include <string>
#include <vector>

#include "batch_store.hpp"
#include "batch_takes.hpp"
#include "commands.hpp"

namespace moodflow::app::batch {

struct SlurmOptions {
  std::string partition, time_limit;
  int max_parallel = 0;   // array tasks at once (%K), 0: as many as Slurm gives
  int per_task = 1;       // takes per array task
  int cpus_per_task = 1;
  bool dry_run = false;   // write the scripts, print the sbatch commands, submit nothing
};

// The array's script (tested on its own): `chunks` tasks over `takes_csv`.
std::string slurm_array_script(const BatchArgs& a, const SlurmOptions& o, const std::string& exe, const std::string& cwd,
                               const std::string& takes_csv, const std::string& log_dir, int chunks);
// A word quoted for bash where it needs to be ('...' with ' as '\'').
std::string shell_quote(const std::string& s);

// Writes the scripts for `todo` (the takes of `list`, the batch's, still to run) and submits them (sbatch); prints
// the job ids. 0 submitted (or nothing left to run), 1 a script or sbatch failed.
int submit_slurm(const BatchArgs& a, const SlurmOptions& o, const Store& store, const std::vector<Take>& list, const std::vector<Take>& todo);

}  // namespace moodflow::app::batch
