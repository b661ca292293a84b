// The takes of `moodflow batch` (see batch_takes.hpp).
#include "batch_takes.hpp"

#include "common/binary_file.hpp"

#include <csv.h>
#include <fmt/format.h>
#include <glob.h>

#include <algorithm>
#include <charconv>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <unistd.h>

namespace moodflow::app::batch {
namespace {

namespace fs = std::filesystem;

bool has_glob_chars(std::string_view s) { return s.find_first_of("*?[") != std::string_view::npos; }

std::string lower_extension(const std::string& path) {
  std::string e = fs::path(path).extension().string();
  std::transform(e.begin(), e.end(), e.begin(), [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return e;
}

bool is_list_extension(const std::string& e) { return e == ".txt" || e == ".list" || e == ".lst" || e == ".csv"; }

std::string trim(std::string_view s) {
  const auto b = s.find_first_not_of(" \t\r\n");
  if (b == std::string_view::npos) return "";
  const auto e = s.find_last_not_of(" \t\r\n");
  return std::string(s.substr(b, e - b + 1));
}

// A row of a row-per-line file under construction, with the line it started on.
struct Row {
  std::vector<std::string> fields;
  int line = 0;
};

struct CsvState {
  std::vector<Row> rows;
  Row current;
  int line = 0;
};

void on_field(void* s, std::size_t n, void* data) {
  auto* st = static_cast<CsvState*>(data);
  if (st->current.fields.empty()) st->current.line = st->line;
  st->current.fields.emplace_back(static_cast<const char*>(s), n);
}

void on_row(int, void* data) {
  auto* st = static_cast<CsvState*>(data);
  st->rows.push_back(std::move(st->current));
  st->current = {};
}

// The rows of a CSV file (libcsv, strict): blank lines and '#' lines outside quoted fields skipped.
Result<std::vector<Row>> read_csv_rows(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  if (!f) return not_found(fmt::format("{}: cannot read the list", path));
  csv_parser p{};
  if (csv_init(&p, CSV_STRICT | CSV_STRICT_FINI | CSV_APPEND_NULL) != 0) return internal_error("libcsv: cannot initialise");
  CsvState st;
  std::string line;
  bool in_row = false;  // a row continues over a quoted line break
  while (std::getline(f, line)) {
    ++st.line;
    if (!in_row && st.current.fields.empty()) {
      const std::string t = trim(line);
      if (t.empty() || t[0] == '#') continue;
    }
    line += '\n';
    const std::size_t rows_before = st.rows.size();
    if (csv_parse(&p, line.data(), line.size(), on_field, on_row, &st) != line.size()) {
      const std::string why = csv_strerror(csv_error(&p));
      csv_free(&p);
      return invalid_argument(fmt::format("{}:{}: {}", path, st.line, why));
    }
    in_row = st.rows.size() == rows_before;  // the line's newline did not end a row: inside quotes
  }
  if (csv_fini(&p, on_field, on_row, &st) != 0) {
    const std::string why = csv_strerror(csv_error(&p));
    csv_free(&p);
    return invalid_argument(fmt::format("{}:{}: {} (an unterminated quote?)", path, st.line, why));
  }
  csv_free(&p);
  for (auto& r : st.rows) {
    for (auto& c : r.fields) c = trim(c);
  }
  return st.rows;
}

struct Pending {
  std::string input, name;
  std::vector<std::pair<std::string, std::string>> args;
  std::string where;  // "LIST:LINE" or the command line's value, for messages
};

// A CSV list: a header naming `input` (and maybe `take`), then one row per take.
Status read_csv_list(const std::string& path, std::vector<Row> rows, std::vector<Pending>& out) {
  const auto& header = rows.front().fields;
  int input_col = -1, take_col = -1;
  for (std::size_t i = 0; i < header.size(); ++i) {
    const std::string& h = header[i];
    if (h.empty()) return invalid_argument(fmt::format("{}:{}: column {} of the header has no name", path, rows.front().line, i + 1));
    if (std::count(header.begin(), header.end(), h) > 1) return invalid_argument(fmt::format("{}:{}: column '{}' twice", path, rows.front().line, h));
    if (h == "input") input_col = static_cast<int>(i);
    if (h == "take") take_col = static_cast<int>(i);
    if (h == "out") {
      return invalid_argument(fmt::format("{}:{}: a column 'out': moodflow batch gives each take its own output folder "
                                          "(DIR/<take>/) as the argument `out`", path, rows.front().line));
    }
  }
  if (input_col < 0) {
    return invalid_argument(fmt::format("{}:{}: the header has no column 'input' (the take's file); it has {}", path,
                                        rows.front().line, fmt::join(header, ", ")));
  }
  for (std::size_t r = 1; r < rows.size(); ++r) {
    const Row& row = rows[r];
    if (row.fields.size() != header.size()) {
      return invalid_argument(fmt::format("{}:{}: {} fields for the header's {}", path, row.line, row.fields.size(), header.size()));
    }
    Pending p;
    p.where = fmt::format("{}:{}", path, row.line);
    p.input = row.fields[static_cast<std::size_t>(input_col)];
    if (p.input.empty()) return invalid_argument(fmt::format("{}: no input", p.where));
    if (take_col >= 0) p.name = row.fields[static_cast<std::size_t>(take_col)];
    for (std::size_t i = 0; i < header.size(); ++i) {
      if (static_cast<int>(i) != input_col && static_cast<int>(i) != take_col) p.args.emplace_back(header[i], row.fields[i]);
    }
    out.push_back(std::move(p));
  }
  return Status::ok();
}

Status read_list(const std::string& path, std::vector<Pending>& out) {
  std::error_code ec;
  if (!fs::is_regular_file(path, ec)) return not_found(fmt::format("{}: no such list file", path));
  if (access(path.c_str(), R_OK) != 0) return not_found(fmt::format("{}: cannot read the list", path));
  // A CSV: by its extension, or a first line (past blanks and comments) naming a column `input`.
  std::ifstream f(path);
  std::string line, first;
  while (first.empty() && std::getline(f, line)) {
    if (const std::string t = trim(line); !t.empty() && t[0] != '#') first = t;
  }
  bool csv = lower_extension(path) == ".csv";
  for (std::size_t b = 0; !csv && b <= first.size();) {
    const std::size_t e = std::min(first.find(',', b), first.size());
    csv = trim(std::string_view(first).substr(b, e - b)) == "input";
    b = e + 1;
  }
  if (csv) {
    auto rows = read_csv_rows(path);
    if (!rows) return rows.status();
    if (rows->empty()) return Status::ok();
    return read_csv_list(path, std::move(*rows), out);
  }
  // One path per line.
  f.clear();
  f.seekg(0);
  int n = 0;
  while (std::getline(f, line)) {
    ++n;
    const std::string t = trim(line);
    if (t.empty() || t[0] == '#') continue;
    out.push_back({t, "", {}, fmt::format("{}:{}", path, n)});
  }
  return Status::ok();
}

// The path made absolute against the working directory, without resolving links (the user's name stays).
std::string absolute(const std::string& p) {
  std::error_code ec;
  const fs::path a = fs::absolute(p, ec);
  return ec ? p : a.lexically_normal().string();
}

}  // namespace

std::string sanitise_name(std::string_view s) {
  std::string out(s);
  for (auto& c : out) {
    // No '.': the batch's own names beside a take's folder (<take>.failed, <take>.partial-*, batch.csv, .batch) all
    // have one, so no take can be named like them.
    const bool ok = (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '_' || c == '-';
    if (!ok) c = '_';
  }
  return out;
}

Result<std::vector<std::string>> take_names(const std::vector<std::string>& inputs, const std::vector<std::string>& explicit_names) {
  const std::size_t n = inputs.size();
  std::vector<fs::path> paths;
  for (const auto& i : inputs) paths.push_back(fs::path(absolute(i)));
  std::vector<int> depth(n, 0);  // parent folders prefixed
  std::vector<std::string> names(n);
  auto name_of = [&](std::size_t i) {
    if (i < explicit_names.size() && !explicit_names[i].empty()) return sanitise_name(explicit_names[i]);
    std::string s = paths[i].stem().string();
    fs::path parent = paths[i].parent_path();
    for (int d = 0; d < depth[i] && parent.has_filename(); ++d, parent = parent.parent_path()) s = parent.filename().string() + "_" + s;
    return sanitise_name(s.empty() ? "take" : s);
  };
  for (;;) {
    std::map<std::string, std::vector<std::size_t>> by;
    for (std::size_t i = 0; i < n; ++i) by[names[i] = name_of(i)].push_back(i);
    bool collided = false;
    for (const auto& [name, ids] : by) {
      if (ids.size() < 2) continue;
      collided = true;
      bool deeper = false;  // a parent folder left to prefix to one of them
      for (std::size_t i : ids) {
        const bool named = i < explicit_names.size() && !explicit_names[i].empty();
        if (!named && std::distance(paths[i].begin(), paths[i].end()) > depth[i] + 2) {
          ++depth[i];
          deeper = true;
        }
      }
      if (!deeper) {
        return invalid_argument(fmt::format("two takes named '{}': {} and {} (name them with a `take` column in a LIST)", name,
                                            inputs[ids[0]], inputs[ids[1]]));
      }
    }
    if (!collided) return names;
  }
}

Result<std::vector<Take>> collect_takes(const std::vector<std::string>& inputs) {
  std::vector<Pending> pending;
  for (const auto& in : inputs) {
    if (has_glob_chars(in)) {
      glob_t g{};
      const int rc = glob(in.c_str(), 0, nullptr, &g);
      if (rc == GLOB_NOMATCH) {
        globfree(&g);
        return not_found(fmt::format("--inputs {}: matches no file", in));
      }
      if (rc != 0) {
        globfree(&g);
        return io_error(fmt::format("--inputs {}: cannot read the folders it names", in));
      }
      std::vector<std::string> matches(g.gl_pathv, g.gl_pathv + g.gl_pathc);  // sorted by glob(3)
      globfree(&g);
      for (auto& m : matches) {
        if (fs::is_directory(m)) continue;
        pending.push_back({m, "", {}, "--inputs " + in});
      }
    } else if (is_list_extension(lower_extension(in))) {
      if (Status s = read_list(in, pending); !s.is_ok()) return s;
    } else {
      pending.push_back({in, "", {}, "--inputs " + in});  // one take (an unreadable one fails on its own)
    }
  }
  if (pending.empty()) return not_found("no takes: --inputs names none");
  std::vector<std::string> ins, given;
  for (const auto& p : pending) {
    ins.push_back(p.input);
    given.push_back(p.name);
  }
  // The same file twice (by its absolute path) is one take listed twice: an error, not a name collision.
  std::map<std::string, std::string> seen;
  for (const auto& p : pending) {
    auto [it, fresh] = seen.emplace(absolute(p.input), p.where);
    if (!fresh) return invalid_argument(fmt::format("{}: {} is listed twice (also at {})", p.where, p.input, it->second));
  }
  auto names = take_names(ins, given);
  if (!names) return names.status();
  std::vector<Take> out;
  for (std::size_t i = 0; i < pending.size(); ++i) out.push_back({(*names)[i], absolute(pending[i].input), std::move(pending[i].args)});
  return out;
}

std::string csv_line(const std::vector<std::string>& fields) {
  std::string out;
  for (std::size_t i = 0; i < fields.size(); ++i) {
    if (i) out += ',';
    const std::string& f = fields[i];
    if (f.find_first_of(",\"\r\n") == std::string::npos && (f.empty() || (f.front() != ' ' && f.back() != ' '))) {
      out += f;
      continue;
    }
    std::string q(f.size() * 2 + 2, '\0');
    q.resize(csv_write(q.data(), q.size(), f.data(), f.size()));
    out += q;
  }
  return out;
}

Status write_takes_csv(const std::vector<Take>& takes, const std::string& path) {
  std::vector<std::string> header = {"take", "input"};
  if (!takes.empty()) {
    for (const auto& [k, v] : takes.front().args) header.push_back(k);
  }
  std::string text = csv_line(header) + '\n';
  for (const auto& t : takes) {
    std::vector<std::string> row = {t.name, t.input};
    bool same = t.args.size() + 2 == header.size();
    for (std::size_t i = 0; same && i < t.args.size(); ++i) same = t.args[i].first == header[i + 2];
    if (!same) {
      return invalid_argument(fmt::format("take {} has other per-take arguments than take {}: every take of a batch comes from "
                                          "LISTs with the same columns, or none has columns", t.name, takes.front().name));
    }
    for (const auto& a : t.args) row.push_back(a.second);
    text += csv_line(row) + '\n';
  }
  return write_file_atomically(path, text, path + ": ");
}

std::vector<Take> chunk_of(const std::vector<Take>& takes, int index, int count) {
  std::vector<Take> out;
  for (std::size_t i = static_cast<std::size_t>(index); i < takes.size(); i += static_cast<std::size_t>(count)) out.push_back(takes[i]);
  return out;
}

Result<std::pair<int, int>> parse_chunk(std::string_view text) {
  const auto slash = text.find('/');
  int i = -1, k = -1;
  auto num = [](std::string_view s, int& v) {
    const auto r = std::from_chars(s.data(), s.data() + s.size(), v);
    return r.ec == std::errc() && r.ptr == s.data() + s.size();
  };
  if (slash == std::string_view::npos || !num(text.substr(0, slash), i) || !num(text.substr(slash + 1), k) || k < 1 || i < 0 || i >= k) {
    return invalid_argument(fmt::format("--chunk {}: expected I/K with 0 <= I < K (e.g. 3/10)", text));
  }
  return std::pair{i, k};
}

}  // namespace moodflow::app::batch
