// The takes of `moodflow batch`: what `--inputs` names (media files, shell globs, LIST files) turned into one Take
// each, with a unique, file-system-safe name (the output folder DIR/<name>/) and the graph arguments of its row.
//
// A LIST is a text file (.txt, .list, .lst: one path per line) or a CSV (.csv, or a first line naming an `input`
// column): RFC 4180, read with libcsv; a `take` column names the take, every other column is a graph argument of that
// take's run (e.g. `speech`). Blank lines and lines starting with '#' are skipped. Paths are as typed in the shell
// that runs `moodflow batch` (relative to its working directory); the batch's own list (DIR/.batch/takes.csv) holds
// them made absolute.
#pragma once

#include <string>
#include <utility>
#include <vector>

#include "moodflow/status.hpp"

namespace moodflow::app::batch {

struct Take {
  std::string name;   // DIR/<name>/: [A-Za-z0-9_-]
  std::string input;  // the graph argument `input`
  std::vector<std::pair<std::string, std::string>> args;  // further graph arguments (a LIST's other columns)
};

// Every take named by `inputs`, in order (a glob's matches sorted). Errors: a LIST that cannot be read or parsed
// (file:line), a glob that matches nothing, a column named `out` (batch gives that), a row without an input, two
// rows of the same name.
Result<std::vector<Take>> collect_takes(const std::vector<std::string>& inputs);

// Names from the inputs' stems; where stems collide, the parent folders are prefixed ("spk1_take1") until they
// differ. `explicit_names[i]` non-empty: that name (sanitised) instead. Error when two takes end with one name.
Result<std::vector<std::string>> take_names(const std::vector<std::string>& inputs, const std::vector<std::string>& explicit_names);

// The name made safe for a folder: anything but [A-Za-z0-9_-] becomes '_' ('.' too: the batch's own names have one).
std::string sanitise_name(std::string_view s);

// One CSV line (no newline): fields quoted (libcsv) only where they hold a comma, a quote or a line break.
std::string csv_line(const std::vector<std::string>& fields);

// The takes as a LIST CSV (take,input,ARG...): the frozen list the batch, its Slurm tasks and its summary read.
// Written to a temporary name and renamed. Takes must share one set of argument names.
Status write_takes_csv(const std::vector<Take>& takes, const std::string& path);

// The takes of chunk `index` of `count`: every count-th take from the index-th (round robin, so that chunks get
// takes from all over the list).
std::vector<Take> chunk_of(const std::vector<Take>& takes, int index, int count);

// "I/K" with 0 <= I < K.
Result<std::pair<int, int>> parse_chunk(std::string_view text);

}  // namespace moodflow::app::batch
