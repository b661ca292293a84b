// Graph files: TOML (toml++) → declarations with source positions → a validated Graph. Every problem
// found is reported (not just the first), each naming file:line:col. Command-line overrides
// (`--set node.param=value`) are applied before validation and validated the same way.
#include <algorithm>
#include <cctype>
#include <filesystem>
#include <fmt/format.h>
#include <fstream>
#include <map>
#include <set>
#include <sstream>
#include <toml++/toml.h>

#include "moodflow/graph.hpp"
#include "moodflow/registry.hpp"

namespace moodflow {

int Graph::find_node(std::string_view id) const noexcept {
  for (std::size_t i = 0; i < nodes.size(); ++i) {
    if (nodes[i].id == id) return static_cast<int>(i);
  }
  return -1;
}

namespace {

struct ValueRef {
  const toml::node* node = nullptr;
  SourcePos pos;
};

struct InputDecl {
  std::string port;
  SourcePos key_pos;
  ValueRef value;
};

struct NodeDecl {
  SourcePos pos;
  std::string id;
  std::string type;
  SourcePos type_pos;
  struct ParamDecl {
    std::string key;
    SourcePos key_pos;
    ValueRef value;
    bool from_file = true;  // false: given with --set
  };
  std::vector<ParamDecl> params;  // in file order; overrides replace
  std::vector<InputDecl> inputs;
  std::optional<ValueRef> sync, on_error, run_inline, when;
  bool type_overridden = false;  // --set id.type=...: the file's parameters the new type lacks are dropped
};

constexpr std::string_view kGraphKeys[] = {"description", "mode", "threads", "capacity", "in_flight", "args", "node"};
constexpr std::string_view kNodeKeys[] = {"id", "type", "in", "sync", "on_error", "inline", "when"};

// The words of the graph's own choices (settings of the graph, a node and a connection).
constexpr ChoiceOption<RunMode> kModes[] = {{"replay", RunMode::kReplay}, {"live", RunMode::kLive}, {"paced", RunMode::kPaced}};
constexpr ChoiceOption<SyncPolicy> kSyncs[] = {
    {"exact", SyncPolicy::kExact}, {"nearest", SyncPolicy::kNearest}, {"latest", SyncPolicy::kLatest}};
constexpr ChoiceOption<ErrorPolicy> kOnErrors[] = {{"stop", ErrorPolicy::kStop}, {"drop", ErrorPolicy::kDrop}};
constexpr ChoiceOption<EdgePolicy> kPolicies[] = {
    {"block", EdgePolicy::kBlock}, {"drop_oldest", EdgePolicy::kDropOldest}, {"latest", EdgePolicy::kLatest}};

std::string_view toml_type_name(const toml::node& n) {
  switch (n.type()) {
    case toml::node_type::string: return "a string";
    case toml::node_type::integer: return "an integer";
    case toml::node_type::floating_point: return "a float";
    case toml::node_type::boolean: return "a boolean";
    case toml::node_type::array: return "an array";
    case toml::node_type::table: return "a table";
    case toml::node_type::date:
    case toml::node_type::time:
    case toml::node_type::date_time: return "a date/time";
    default: return "nothing";
  }
}

std::string value_text(const toml::node& n) {
  std::ostringstream os;
  if (auto s = n.as_string()) {
    os << '"' << s->get() << '"';
  } else {
    n.visit([&](const auto& v) { os << v; });
  }
  return os.str();
}

std::string number_text(double v) {
  if (std::isinf(v)) return v > 0 ? "inf" : "-inf";
  if (v == std::floor(v) && std::fabs(v) < 1e15) return fmt::format("{}", static_cast<long long>(v));
  return fmt::format("{}", v);
}

std::vector<std::string_view> split_choices(std::string_view c) {
  std::vector<std::string_view> out;
  std::size_t start = 0;
  while (start <= c.size()) {
    const std::size_t bar = c.find('|', start);
    const std::size_t end = bar == std::string_view::npos ? c.size() : bar;
    out.push_back(c.substr(start, end - start));
    if (bar == std::string_view::npos) break;
    start = bar + 1;
  }
  return out;
}

std::string suggestion(std::string_view word, const std::vector<std::string_view>& candidates) {
  std::string s = did_you_mean(word, candidates);
  if (s.empty() && word.size() >= 3) {
    for (auto c : candidates) {
      if (c.substr(0, word.size()) == word) {
        s = std::string(c);
        break;
      }
    }
  }
  return s.empty() ? std::string() : fmt::format(" (did you mean '{}'?)", s);
}

class Loader {
 public:
  Loader(std::string file, Diagnostics& d) : file_(std::move(file)), diags_(d) {}

  std::optional<Graph> load(std::string_view text, const std::vector<Override>& overrides) {
    try {
      doc_ = toml::parse(text, file_);
    } catch (const toml::parse_error& e) {
      diags_.error(pos_of(e.source()), fmt::format("invalid TOML: {}", e.description()));
      return std::nullopt;
    }
    read_graph();
    apply_overrides(overrides);
    Graph g = validate();
    if (diags_.has_errors()) return std::nullopt;
    return g;
  }

  // Parameters alone (the test harness): `text` holds `key = value` lines for one node of `spec`.
  std::optional<std::vector<ParamValue>> params_only(const NodeSpec& spec, std::string_view text) {
    try {
      doc_ = toml::parse(text, file_);
    } catch (const toml::parse_error& e) {
      diags_.error(pos_of(e.source()), fmt::format("invalid TOML: {}", e.description()));
      return std::nullopt;
    }
    NodeDecl d;
    d.id = "node";
    d.pos = {file_, 1, 1};
    for (auto&& [k, v] : doc_) d.params.push_back({std::string(k.str()), pos_of(k.source()), ValueRef{&v, pos_of(v)}});
    GraphNode n;
    n.spec = &spec;
    validate_params(d, n);
    if (diags_.has_errors()) return std::nullopt;
    return n.params;
  }

 private:
  SourcePos pos_of(const toml::source_region& r) const {
    return {file_, static_cast<int>(r.begin.line), static_cast<int>(r.begin.column)};
  }
  SourcePos pos_of(const toml::node& n) const { return pos_of(n.source()); }

  void read_graph() {
    for (auto&& [k, v] : doc_) {
      const std::string key(k.str());
      const SourcePos kp = pos_of(k.source());
      if (key == "node") continue;
      if (key == "args") {
        read_args(v);
        continue;
      }
      if (std::find(std::begin(kGraphKeys), std::end(kGraphKeys), key) == std::end(kGraphKeys)) {
        diags_.error(kp, fmt::format("unknown graph setting '{}'{}", key,
                                     suggestion(key, {std::begin(kGraphKeys), std::end(kGraphKeys)})));
        continue;
      }
      graph_keys_[key] = ValueRef{&v, pos_of(v)};
    }
    const toml::node* nodes = doc_.get("node");
    if (nodes == nullptr) {
      diags_.error({file_, 1, 1}, "the graph has no nodes (add [[node]] tables)");
      return;
    }
    const toml::array* arr = nodes->as_array();
    if (arr == nullptr) {
      diags_.error(pos_of(*nodes), "'node' must be an array of tables: write each node as [[node]]");
      return;
    }
    for (const toml::node& el : *arr) {
      const toml::table* t = el.as_table();
      if (t == nullptr) {
        diags_.error(pos_of(el), "each 'node' entry must be a table");
        continue;
      }
      read_node(*t);
    }
  }

  // [args]: name = "default" | number | boolean, or name = { default = ..., doc = "..." } (no default: required).
  void read_args(const toml::node& v) {
    const toml::table* t = v.as_table();
    if (t == nullptr) {
      diags_.error(pos_of(v), fmt::format("'args' must be a table of name = \"default\", not {}", toml_type_name(v)));
      return;
    }
    for (auto&& [k, a] : *t) {
      GraphArg ga;
      ga.name = std::string(k.str());
      ga.pos = pos_of(k.source());
      if (!valid_arg_name(ga.name)) {
        diags_.error(ga.pos, fmt::format("graph argument '{}': names hold only letters, digits and '_'", ga.name));
        continue;
      }
      const toml::node* def = &a;
      if (const toml::table* at = a.as_table()) {
        def = at->get("default");
        for (auto&& [ak, av] : *at) {
          const std::string key(ak.str());
          if (key == "doc") {
            if (av.is_string()) {
              ga.doc = av.as_string()->get();
            } else {
              diags_.error(pos_of(av), fmt::format("graph argument '{}': 'doc' must be a string", ga.name));
            }
          } else if (key != "default") {
            diags_.error(pos_of(ak.source()), fmt::format("graph argument '{}' has no setting '{}'{}", ga.name, key,
                                                          suggestion(key, {"default", "doc"})));
          }
        }
      }
      if (def != nullptr) {
        if (def->is_string()) {
          ga.value = def->as_string()->get();
        } else if (def->is_number() || def->is_boolean()) {
          ga.value = value_text(*def);
        } else {
          diags_.error(pos_of(*def), fmt::format("graph argument '{}': the default must be a string, number or "
                                                 "boolean, not {}", ga.name, toml_type_name(*def)));
          continue;
        }
      }
      args_.push_back({std::move(ga), def != nullptr});
    }
  }

  static bool valid_arg_name(std::string_view n) {
    return !n.empty() && std::all_of(n.begin(), n.end(), [](unsigned char c) { return std::isalnum(c) || c == '_'; });
  }

  // Expands "${name}" in a string value ("$${" is a literal "${"). Returns nullopt (reported) on an unknown or
  // unset argument.
  std::optional<std::string> expand(std::string_view text, const SourcePos& pos) {
    std::string out;
    for (std::size_t i = 0; i < text.size(); ++i) {
      if (text.compare(i, 3, "$${") == 0) {
        out += "${";
        i += 2;
        continue;
      }
      if (text.compare(i, 2, "${") != 0) {
        out += text[i];
        continue;
      }
      const std::size_t close = text.find('}', i + 2);
      if (close == std::string_view::npos) {
        diags_.error(pos, fmt::format("\"{}\": '${{' without a closing '}}' (write $${{ for a literal ${{)", text));
        return std::nullopt;
      }
      const std::string name(text.substr(i + 2, close - i - 2));
      auto it = std::find_if(args_.begin(), args_.end(), [&](const ArgState& a) { return a.arg.name == name; });
      if (it == args_.end()) {
        std::vector<std::string_view> names;
        for (const auto& a : args_) names.push_back(a.arg.name);
        diags_.error(pos, fmt::format("unknown graph argument '{}'{}; declare it in [args] (name = \"default\")",
                                      name, suggestion(name, names)));
        return std::nullopt;
      }
      if (!it->has_value && it->reported) return std::nullopt;
      if (!it->has_value) {
        diags_.error(pos, fmt::format("graph argument '{}' (declared at line {}) has no default and is not given: "
                                      "add --arg {}=VALUE", name, it->arg.pos.line, name));
        it->reported = true;
        return std::nullopt;
      }
      out += it->arg.value;
      i = close;
    }
    return out;
  }

  // A parameter value with its graph arguments expanded: the node itself where it holds none. A value that is
  // exactly one "${name}" takes the argument's text as a TOML value for a non-text parameter (numbers, booleans).
  std::optional<ValueRef> substitute(const ValueRef& r, ParamType type) {
    auto has_ref = [](const toml::node& n) { return n.is_string() && n.as_string()->get().find("${") != std::string::npos; };
    if (const toml::array* a = r.node->as_array()) {
      if (std::none_of(a->begin(), a->end(), has_ref)) return r;
      toml::array out;
      for (const auto& e : *a) {
        if (!has_ref(e)) {
          e.visit([&](const auto& x) { out.push_back(x); });
          continue;
        }
        auto v = expand(e.as_string()->get(), r.pos);
        if (!v) return std::nullopt;
        out.push_back(*v);
      }
      return keep(std::move(out), r.pos);
    }
    if (!has_ref(*r.node)) return r;
    const std::string& text = r.node->as_string()->get();
    auto v = expand(text, r.pos);
    if (!v) return std::nullopt;
    const bool whole = text.size() > 3 && text.rfind("${", 0) == 0 && text.find("${", 2) == std::string::npos &&
                       text.back() == '}';
    const bool textual = type == ParamType::kString || type == ParamType::kPath || type == ParamType::kChoice ||
                         type == ParamType::kStringList;
    if (whole && !textual) {
      try {
        override_docs_.push_back(std::make_unique<toml::table>(toml::parse("v = " + *v)));
        return ValueRef{override_docs_.back()->get("v"), r.pos};
      } catch (const toml::parse_error&) {
      }
    }
    return keep(toml::value<std::string>(*v), r.pos);
  }

  template <class N>
  ValueRef keep(N&& node, const SourcePos& pos) {
    auto t = std::make_unique<toml::table>();
    t->insert("v", std::forward<N>(node));
    override_docs_.push_back(std::move(t));
    return ValueRef{override_docs_.back()->get("v"), pos};
  }

  void read_node(const toml::table& t) {
    NodeDecl d;
    d.pos = pos_of(t);
    for (auto&& [k, v] : t) {
      const std::string key(k.str());
      const SourcePos kp = pos_of(k.source());
      if (key == "id" || key == "type") {
        if (!v.is_string()) {
          diags_.error(pos_of(v), fmt::format("'{}' must be a string, not {}", key, toml_type_name(v)));
          continue;
        }
        (key == "id" ? d.id : d.type) = v.as_string()->get();
        if (key == "type") d.type_pos = pos_of(v);
        if (key == "id" && d.id.empty()) diags_.error(pos_of(v), "node id must not be empty");
        // An id is referenced as "id.output" and "--set id.param=": letters, digits, '_' and '-' only.
        if (key == "id" && !d.id.empty() &&
            !std::all_of(d.id.begin(), d.id.end(), [](unsigned char ch) { return std::isalnum(ch) || ch == '_' || ch == '-'; })) {
          diags_.error(pos_of(v), fmt::format("node id '{}' may hold only letters, digits, '_' and '-' (it is referenced as \"{}.output\")",
                                              d.id, d.id));
        }
      } else if (key == "in") {
        const toml::table* in = v.as_table();
        if (in == nullptr) {
          diags_.error(pos_of(v), fmt::format("'in' must be a table of input = \"node.output\", not {}",
                                              toml_type_name(v)));
          continue;
        }
        for (auto&& [ik, iv] : *in) d.inputs.push_back({std::string(ik.str()), pos_of(ik.source()), {&iv, pos_of(iv)}});
      } else if (key == "sync") {
        d.sync = ValueRef{&v, pos_of(v)};
      } else if (key == "on_error") {
        d.on_error = ValueRef{&v, pos_of(v)};
      } else if (key == "inline") {
        d.run_inline = ValueRef{&v, pos_of(v)};
      } else if (key == "when") {
        d.when = ValueRef{&v, pos_of(v)};
      } else {
        d.params.push_back({key, kp, ValueRef{&v, pos_of(v)}});
      }
    }
    if (d.id.empty() && !t.contains("id")) diags_.error(d.pos, "node has no 'id'");
    if (d.type.empty() && !t.contains("type")) {
      diags_.error(d.pos, fmt::format("node '{}' has no 'type' (`moodflow nodes` lists them)", d.id));
    }
    decls_.push_back(std::move(d));
  }

  void apply_overrides(const std::vector<Override>& overrides) {
    for (const auto& o : overrides) {
      if (o.kind == Override::Kind::kArg) {
        apply_arg(o);
        continue;
      }
      SourcePos pos{fmt::format("--set {}={}", o.key, o.value), 0, 0};
      // Values parse as TOML where they can ("3", "true", "[1, 2]"); otherwise they are bare strings.
      toml::table t;
      try {
        t = toml::parse("v = " + o.value);
      } catch (const toml::parse_error&) {
        t = toml::table{};
        t.insert("v", o.value);
      }
      override_docs_.push_back(std::make_unique<toml::table>(std::move(t)));
      const toml::node* v = override_docs_.back()->get("v");
      const ValueRef ref{v, pos};
      const std::size_t dot = o.key.find('.');
      if (dot == std::string::npos) {
        if (o.key == "node" ||
            std::find(std::begin(kGraphKeys), std::end(kGraphKeys), o.key) == std::end(kGraphKeys)) {
          diags_.error(pos, fmt::format("unknown graph setting '{}'{}; to set a node parameter write "
                                        "node_id.param=value",
                                        o.key, suggestion(o.key, {std::begin(kGraphKeys), std::end(kGraphKeys) - 1})));
          continue;
        }
        graph_keys_[o.key] = ref;
        continue;
      }
      const std::string id = o.key.substr(0, dot), key = o.key.substr(dot + 1);
      auto it = std::find_if(decls_.begin(), decls_.end(), [&](const NodeDecl& d) { return d.id == id; });
      if (it == decls_.end()) {
        std::vector<std::string_view> ids;
        for (const auto& d : decls_) ids.push_back(d.id);
        diags_.error(pos, fmt::format("no node with id '{}'{}", id, suggestion(id, ids)));
        continue;
      }
      if (key == "sync") {
        it->sync = ref;
      } else if (key == "on_error") {
        it->on_error = ref;
      } else if (key == "inline") {
        it->run_inline = ref;
      } else if (key == "when") {
        it->when = ref;
      } else if (key == "type") {
        // Swapping a node's type (a camera for a paced recording, say): the inputs stay, and the file's parameters
        // the new type does not have are dropped (validate_params says which).
        if (!v->is_string()) {
          diags_.error(pos, "'type' must be a string");
        } else {
          it->type = v->as_string()->get();
          it->type_pos = pos;
          it->type_overridden = true;
        }
      } else if (key == "id" || key == "in") {
        diags_.error(pos, fmt::format("'{}' cannot be overridden from the command line", key));
      } else {
        auto p = std::find_if(it->params.begin(), it->params.end(), [&](const auto& kv) { return kv.key == key; });
        if (p != it->params.end()) {
          p->value = ref;
          p->key_pos = pos;
          p->from_file = false;
        } else {
          it->params.push_back({key, pos, ref, false});
        }
      }
    }
  }

  void apply_arg(const Override& o) {
    const SourcePos pos{fmt::format("--arg {}={}", o.key, o.value), 0, 0};
    auto it = std::find_if(args_.begin(), args_.end(), [&](const ArgState& a) { return a.arg.name == o.key; });
    if (it == args_.end()) {
      std::vector<std::string_view> names;
      for (const auto& a : args_) names.push_back(a.arg.name);
      std::string declared;
      for (const auto& a : args_) declared += (declared.empty() ? "" : ", ") + a.arg.name;
      diags_.error(pos, fmt::format("the graph has no argument '{}'{} ({})", o.key, suggestion(o.key, names),
                                    declared.empty() ? std::string("it declares none: add an [args] table")
                                                     : "it declares: " + declared));
      return;
    }
    it->arg.value = o.value;
    it->arg.given = true;
    it->has_value = true;
  }

  template <class Int>
  std::optional<Int> int_setting(const std::string& key, long long lo, long long hi) {
    auto it = graph_keys_.find(key);
    if (it == graph_keys_.end()) return std::nullopt;
    const auto& [n, pos] = it->second;
    if (!n->is_integer()) {
      diags_.error(pos, fmt::format("'{}' must be an integer, not {}", key, toml_type_name(*n)));
      return std::nullopt;
    }
    const long long v = n->as_integer()->get();
    if (v < lo || v > hi) {
      diags_.error(pos, fmt::format("'{}' = {} is out of range {} .. {}", key, v, lo, hi));
      return std::nullopt;
    }
    return static_cast<Int>(v);
  }

  std::optional<std::string> choice_value(const ValueRef& r, std::string_view what, std::string_view choices) {
    if (!r.node->is_string()) {
      diags_.error(r.pos, fmt::format("{} must be one of {}, not {}", what, choices, toml_type_name(*r.node)));
      return std::nullopt;
    }
    std::string v = r.node->as_string()->get();
    const auto opts = split_choices(choices);
    if (std::find(opts.begin(), opts.end(), v) == opts.end()) {
      diags_.error(r.pos, fmt::format("{} must be one of {}, not \"{}\"{}", what, choices, v, suggestion(v, opts)));
      return std::nullopt;
    }
    return v;
  }

  template <class E, std::size_t N>
  std::optional<E> choice_setting(const ValueRef& r, std::string_view what, const ChoiceOption<E> (&options)[N]) {
    std::string words;
    for (const auto& o : options) words += (words.empty() ? "" : "|") + std::string(o.name);
    const auto v = choice_value(r, what, words);
    if (!v) return std::nullopt;
    for (const auto& o : options) {
      if (o.name == *v) return o.value;
    }
    return std::nullopt;
  }

  // Converts a TOML value to a parameter value of the declared type, with range/choice checks.
  std::optional<ParamValue> convert(const ParamSpec& ps, const ValueRef& r, const std::string& what) {
    const toml::node& n = *r.node;
    auto type_error = [&](std::string_view expected) {
      diags_.error(r.pos, fmt::format("{} expects {}, got {} ({})", what, expected, toml_type_name(n), value_text(n)));
      return std::nullopt;
    };
    auto check_range = [&](double v) {
      if (ps.has_range && (v < ps.range.min || v > ps.range.max)) {
        diags_.error(r.pos, fmt::format("{} = {} is out of range {} .. {}", what, number_text(v),
                                        number_text(ps.range.min), number_text(ps.range.max)));
        return false;
      }
      return true;
    };
    switch (ps.type) {
      case ParamType::kBool:
        if (!n.is_boolean()) return type_error("a boolean (true or false)");
        return ParamValue{n.as_boolean()->get()};
      case ParamType::kInt: {
        if (!n.is_integer()) return type_error("an integer");
        const std::int64_t v = n.as_integer()->get();
        if (!check_range(static_cast<double>(v))) return std::nullopt;
        return ParamValue{v};
      }
      case ParamType::kDouble: {
        if (!n.is_number()) return type_error("a number");
        const double v = n.is_integer() ? static_cast<double>(n.as_integer()->get()) : n.as_floating_point()->get();
        if (!std::isfinite(v)) {
          diags_.error(r.pos, fmt::format("{} must be finite, not {}", what, number_text(v)));
          return std::nullopt;
        }
        if (!check_range(v)) return std::nullopt;
        return ParamValue{v};
      }
      case ParamType::kString:
      case ParamType::kPath:
        if (!n.is_string()) return type_error(ps.type == ParamType::kPath ? "a path (string)" : "a string");
        // An empty path is "none" only for a path that is optional and empty by default (a performer bundle, say).
        if (ps.type == ParamType::kPath && n.as_string()->get().empty() &&
            (ps.required || !std::holds_alternative<std::string>(ps.def) || !std::get<std::string>(ps.def).empty())) {
          diags_.error(r.pos, fmt::format("{} must not be an empty path", what));
          return std::nullopt;
        }
        return ParamValue{n.as_string()->get()};
      case ParamType::kChoice: {
        auto v = choice_value(r, what, ps.choices);
        if (!v) return std::nullopt;
        return ParamValue{*v};
      }
      case ParamType::kDoubleList: {
        const toml::array* a = n.as_array();
        if (a == nullptr) return type_error("an array of numbers");
        std::vector<double> out;
        for (const auto& e : *a) {
          // An element's own position in the graph file; a --set value's elements are named by the override.
          const SourcePos ep = r.pos.line > 0 && pos_of(e).line > 0 ? pos_of(e) : r.pos;
          if (!e.is_number()) {
            diags_.error(ep, fmt::format("{} expects an array of numbers, found {}", what, toml_type_name(e)));
            return std::nullopt;
          }
          const double v = e.is_integer() ? static_cast<double>(e.as_integer()->get()) : e.as_floating_point()->get();
          if (!std::isfinite(v)) {
            diags_.error(ep, fmt::format("{} must hold finite numbers, not {}", what, number_text(v)));
            return std::nullopt;
          }
          if (!check_range(v)) return std::nullopt;
          out.push_back(v);
        }
        return ParamValue{std::move(out)};
      }
      case ParamType::kStringList: {
        const toml::array* a = n.as_array();
        if (a == nullptr) return type_error("an array of strings");
        std::vector<std::string> out;
        for (const auto& e : *a) {
          if (!e.is_string()) {
            diags_.error(r.pos, fmt::format("{} expects an array of strings, found {}", what, toml_type_name(e)));
            return std::nullopt;
          }
          out.push_back(e.as_string()->get());
        }
        return ParamValue{std::move(out)};
      }
    }
    return std::nullopt;
  }

  Graph validate() {
    Graph g;
    g.path = file_;
    if (auto it = graph_keys_.find("description"); it != graph_keys_.end()) {
      if (auto s = it->second.node->as_string()) {
        g.description = s->get();
      } else {
        diags_.error(it->second.pos, "'description' must be a string");
      }
    }
    if (auto it = graph_keys_.find("mode"); it != graph_keys_.end()) {
      if (auto m = choice_setting(it->second, "'mode'", kModes)) g.mode = *m;
    }
    if (auto v = int_setting<int>("threads", 1, 64)) g.threads = *v;
    if (auto v = int_setting<int>("capacity", 1, 1'000'000)) g.capacity = *v;
    if (auto v = int_setting<int>("in_flight", 0, 1'000'000)) g.in_flight = *v;

    drop_nodes_that_are_off();
    // Nodes: ids, types, parameters.
    std::map<std::string, int> ids;
    for (const auto& d : decls_) {
      GraphNode n;
      n.id = d.id;
      n.pos = d.pos;
      if (!d.id.empty()) {
        auto [it, fresh] = ids.emplace(d.id, static_cast<int>(g.nodes.size()));
        if (!fresh) {
          diags_.error(d.pos, fmt::format("duplicate node id '{}' (first defined at line {})", d.id,
                                          g.nodes[static_cast<std::size_t>(it->second)].pos.line));
        }
      }
      if (!d.type.empty()) {
        n.spec = Registry::instance().find(d.type);
        if (n.spec == nullptr) {
          std::vector<std::string_view> names;
          for (const auto* s : Registry::instance().all()) names.push_back(s->type);
          diags_.error(d.type_pos, fmt::format("unknown node type '{}'{}", d.type, suggestion(d.type, names)));
        }
      }
      if (n.spec != nullptr) {
        validate_params(d, n);
        n.sync = n.spec->traits.sync;
        n.run_inline = n.spec->traits.cheap;
      }
      if (d.sync) {
        if (auto v = choice_setting(*d.sync, "'sync'", kSyncs)) n.sync = *v;
      }
      if (d.on_error) {
        if (auto v = choice_setting(*d.on_error, "'on_error'", kOnErrors)) n.on_error = *v;
      }
      if (d.run_inline) {
        if (d.run_inline->node->is_boolean()) {
          n.run_inline = d.run_inline->node->as_boolean()->get();
        } else {
          diags_.error(d.run_inline->pos, "'inline' must be true or false");
        }
      }
      g.nodes.push_back(std::move(n));
    }

    // Connections.
    for (std::size_t ni = 0; ni < decls_.size(); ++ni) {
      const NodeDecl& d = decls_[ni];
      GraphNode& n = g.nodes[ni];
      if (n.spec == nullptr) continue;
      n.input_edges.assign(n.spec->inputs.size(), -1);
      n.output_edges.assign(n.spec->outputs.size(), {});
      for (const auto& in : d.inputs) {
        attempted_[static_cast<long>(ni)].insert(in.port);
        connect(g, ids, static_cast<int>(ni), in);
      }
    }
    for (auto& n : g.nodes) {
      if (n.spec == nullptr) continue;
      for (std::size_t i = 0; i < n.spec->inputs.size(); ++i) {
        const PortSpec& p = n.spec->inputs[i];
        if (n.input_edges[i] < 0 && !p.optional && !attempted_[&n - g.nodes.data()].count(std::string(p.name))) {
          diags_.error(n.pos, fmt::format("node '{}' ({}): input '{}' ({}) is not connected; add in = {{ {} = "
                                          "\"node.output\" }}",
                                          n.id, n.spec->type, p.name, p.type, p.name));
        }
      }
    }
    for (std::size_t ei = 0; ei < g.edges.size(); ++ei) {
      const Edge& e = g.edges[ei];
      g.nodes[static_cast<std::size_t>(e.from_node)].output_edges[static_cast<std::size_t>(e.from_output)].push_back(
          static_cast<int>(ei));
    }
    order_and_check_types(g);
    // An argument without a default must be given, used or not (a batch's `input`, say).
    for (auto& a : args_) {
      if (!a.has_value && !a.reported) {
        diags_.error(a.arg.pos, fmt::format("graph argument '{}' has no default and is not given: add --arg {}=VALUE",
                                            a.arg.name, a.arg.name));
      }
      g.args.push_back(a.arg);
    }
    return g;
  }

  void validate_params(const NodeDecl& d, GraphNode& n) {
    const NodeSpec& s = *n.spec;
    n.params.resize(s.params.size());
    std::vector<bool> given(s.params.size(), false);
    std::vector<std::string_view> names;
    for (const auto& p : s.params) names.push_back(p.name);
    for (const auto& k : kNodeKeys) names.push_back(k);
    std::vector<std::string> dropped;
    for (const auto& [key, key_pos, ref, from_file] : d.params) {
      const int pi = s.find_param(key);
      if (pi < 0 && d.type_overridden && from_file) {
        dropped.push_back(key);
        continue;
      }
      if (pi < 0) {
        diags_.error(key_pos, fmt::format("node '{}' ({}) has no parameter '{}'{}", d.id, s.type, key,
                                          suggestion(key, names)));
        continue;
      }
      const ParamSpec& ps = s.params[static_cast<std::size_t>(pi)];
      given[static_cast<std::size_t>(pi)] = true;
      const std::optional<ValueRef> value = substitute(ref, ps.type);
      if (!value) continue;
      if (auto v = convert(ps, *value, fmt::format("parameter '{}' of node '{}'", key, d.id))) {
        n.params[static_cast<std::size_t>(pi)] = std::move(*v);
      }
    }
    if (!dropped.empty()) {
      std::string list;
      for (const auto& k : dropped) list += (list.empty() ? "" : ", ") + k;
      diags_.warning(d.type_pos, fmt::format("node '{}' is a {} now: the file's parameters {} do not apply to it and are dropped", d.id, s.type, list));
    }
    for (std::size_t i = 0; i < s.params.size(); ++i) {
      if (given[i]) continue;
      if (s.params[i].required) {
        diags_.error(d.pos, fmt::format("node '{}' ({}): missing required parameter '{}' ({}: {})", d.id, s.type,
                                        s.params[i].name, to_string(s.params[i].type), s.params[i].doc));
      } else {
        n.params[i] = s.params[i].def;
      }
    }
  }

  // `when = "${arg}"` (or true/false): the node is in the graph only when the text is not empty and not "false",
  // "off", "no" or "0" — a node that needs a performer bundle, say, when one is given. An input connected to a node
  // that is off is left unconnected when it is optional, and is an error otherwise.
  void drop_nodes_that_are_off() {
    std::vector<NodeDecl> kept;
    for (auto& d : decls_) {
      bool on = true;
      std::string why;
      if (d.when) {
        const toml::node& v = *d.when->node;
        const std::string where = d.when->pos.line > 0 ? fmt::format("line {}", d.when->pos.line) : d.when->pos.file;
        if (v.is_boolean()) {
          on = v.as_boolean()->get();
          why = fmt::format("its when is false ({})", where);
        } else if (!v.is_string()) {
          diags_.error(d.when->pos, fmt::format("'when' must be a string (\"${{arg}}\") or a boolean, not {}", toml_type_name(v)));
        } else if (const std::optional<std::string> text = expand(v.as_string()->get(), d.when->pos)) {  // else reported
          std::string low;
          for (char ch : *text) low += static_cast<char>(std::tolower(static_cast<unsigned char>(ch)));
          on = !(low.empty() || low == "false" || low == "off" || low == "no" || low == "0");
          why = fmt::format("its when = \"{}\" is \"{}\" ({})", v.as_string()->get(), *text, where);
        }
      }
      if (on) {
        kept.push_back(std::move(d));
      } else {
        off_reason_[d.id] = why;
      }
    }
    decls_ = std::move(kept);
  }

  void connect(Graph& g, const std::map<std::string, int>& ids, int ni, const InputDecl& in) {
    GraphNode& n = g.nodes[static_cast<std::size_t>(ni)];
    const int ii = n.spec->find_input(in.port);
    if (ii < 0) {
      std::vector<std::string_view> names;
      for (const auto& p : n.spec->inputs) names.push_back(p.name);
      if (names.empty()) {
        diags_.error(in.key_pos, fmt::format("node '{}' ({}) is a source and has no inputs", n.id, n.spec->type));
      } else {
        diags_.error(in.key_pos, fmt::format("node '{}' ({}) has no input '{}'{}", n.id, n.spec->type, in.port,
                                             suggestion(in.port, names)));
      }
      return;
    }
    Edge e;
    e.to_node = ni;
    e.to_input = ii;
    e.capacity = 0;  // filled from the graph default below
    e.pos = in.value.pos;
    const toml::node* from = in.value.node;
    if (const toml::table* t = in.value.node->as_table()) {
      from = t->get("from");
      for (auto&& [k, v] : *t) {
        const std::string key(k.str());
        if (key == "from") continue;
        if (key == "policy") {
          if (auto p = choice_setting({&v, pos_of(v)}, "'policy'", kPolicies)) e.policy = *p;
        } else if (key == "capacity") {
          if (!v.is_integer() || v.as_integer()->get() < 1 || v.as_integer()->get() > 1'000'000) {
            diags_.error(pos_of(v), "'capacity' must be an integer in 1 .. 1000000");
          } else {
            e.capacity = static_cast<int>(v.as_integer()->get());
          }
        } else {
          diags_.error(pos_of(k.source()), fmt::format("unknown connection setting '{}'{}", key,
                                                        suggestion(key, {"from", "policy", "capacity"})));
        }
      }
      if (from == nullptr) {
        diags_.error(in.value.pos, fmt::format("connection to input '{}' has no 'from'", in.port));
        return;
      }
    }
    if (!from->is_string()) {
      diags_.error(pos_of(*from).line ? pos_of(*from) : in.value.pos,
                   fmt::format("input '{}' must name an output as \"node.output\", not {}", in.port,
                               toml_type_name(*from)));
      return;
    }
    const std::string ref = from->as_string()->get();
    const SourcePos rp = pos_of(*from).line ? pos_of(*from) : in.value.pos;
    const std::size_t dot = ref.find('.');
    if (dot == std::string::npos || dot == 0 || dot + 1 == ref.size()) {
      diags_.error(rp, fmt::format("input '{}': \"{}\" should be \"node.output\"", in.port, ref));
      return;
    }
    const std::string src_id = ref.substr(0, dot), src_port = ref.substr(dot + 1);
    auto it = ids.find(src_id);
    if (it == ids.end() && off_reason_.count(src_id)) {
      if (n.spec->inputs[static_cast<std::size_t>(ii)].optional) return;  // an optional input stays unconnected
      diags_.error(rp, fmt::format("input '{}' of node '{}' comes from node '{}', which is off: {}; give the node a "
                                   "`when` of its own, or the argument a value",
                                   in.port, n.id, src_id, off_reason_.at(src_id)));
      return;
    }
    if (it == ids.end()) {
      std::vector<std::string_view> names;
      for (const auto& [k, v] : ids) names.push_back(k);
      diags_.error(rp, fmt::format("input '{}' of node '{}' is connected to unknown node '{}'{}", in.port, n.id,
                                   src_id, suggestion(src_id, names)));
      return;
    }
    const GraphNode& src = g.nodes[static_cast<std::size_t>(it->second)];
    if (src.spec == nullptr) return;  // already reported
    const int oi = src.spec->find_output(src_port);
    if (oi < 0) {
      std::vector<std::string_view> names;
      for (const auto& p : src.spec->outputs) names.push_back(p.name);
      diags_.error(rp, fmt::format("node '{}' ({}) has no output '{}'{}", src_id, src.spec->type, src_port,
                                   names.empty() ? std::string(" (it is a sink and has no outputs)")
                                                 : suggestion(src_port, names)));
      return;
    }
    if (n.input_edges[static_cast<std::size_t>(ii)] >= 0) {
      diags_.error(in.key_pos, fmt::format("input '{}' of node '{}' is connected twice", in.port, n.id));
      return;
    }
    e.from_node = it->second;
    e.from_output = oi;
    n.input_edges[static_cast<std::size_t>(ii)] = static_cast<int>(g.edges.size());
    g.edges.push_back(e);
  }

  void order_and_check_types(Graph& g) {
    const std::size_t n = g.nodes.size();
    for (auto& e : g.edges) {
      if (e.capacity == 0) e.capacity = g.capacity;
    }
    // Kahn's algorithm, ties broken by file order so the order is stable.
    std::vector<int> indeg(n, 0);
    for (const auto& e : g.edges) indeg[static_cast<std::size_t>(e.to_node)]++;
    std::vector<int> order;
    std::vector<bool> placed(n, false);
    for (bool progress = true; progress;) {
      progress = false;
      for (std::size_t i = 0; i < n; ++i) {
        if (placed[i] || indeg[i] != 0) continue;
        placed[i] = true;
        order.push_back(static_cast<int>(i));
        progress = true;
        for (const auto& e : g.edges) {
          if (e.from_node == static_cast<int>(i)) indeg[static_cast<std::size_t>(e.to_node)]--;
        }
      }
    }
    if (order.size() != n) report_cycles(g, placed);
    g.topo_order = order;

    // Resolve output types in order (same_as follows an input's upstream), then check each edge.
    for (int ni : order) {
      GraphNode& node = g.nodes[static_cast<std::size_t>(ni)];
      if (node.spec == nullptr) continue;
      node.output_types.clear();
      for (const auto& p : node.spec->outputs) {
        std::string t(p.type);
        if (!p.same_as.empty()) {
          const int ii = node.spec->find_input(p.same_as);
          const int ei = ii >= 0 ? node.input_edges[static_cast<std::size_t>(ii)] : -1;
          if (ei >= 0) {
            const Edge& e = g.edges[static_cast<std::size_t>(ei)];
            const GraphNode& src = g.nodes[static_cast<std::size_t>(e.from_node)];
            if (!src.output_types.empty()) t = src.output_types[static_cast<std::size_t>(e.from_output)];
          }
        }
        node.output_types.push_back(t);
      }
      for (std::size_t ii = 0; ii < node.input_edges.size(); ++ii) {
        const int ei = node.input_edges[ii];
        if (ei < 0) continue;
        const Edge& e = g.edges[static_cast<std::size_t>(ei)];
        const GraphNode& src = g.nodes[static_cast<std::size_t>(e.from_node)];
        if (src.output_types.empty()) continue;
        const std::string& have = src.output_types[static_cast<std::size_t>(e.from_output)];
        const std::string_view want = node.spec->inputs[ii].type;
        if (want != "any" && have != "any" && have != want) {
          diags_.error(e.pos, fmt::format("type mismatch: input '{}' of node '{}' ({}) takes {}, but '{}.{}' "
                                          "carries {}",
                                          node.spec->inputs[ii].name, node.id, node.spec->type, want, src.id,
                                          src.spec->outputs[static_cast<std::size_t>(e.from_output)].name, have));
        }
      }
    }
  }

  void report_cycles(const Graph& g, const std::vector<bool>& placed) {
    // Walk back from an unplaced node along unplaced producers until a node repeats: that is a cycle.
    std::set<int> reported;
    for (std::size_t start = 0; start < g.nodes.size(); ++start) {
      if (placed[start] || reported.count(static_cast<int>(start))) continue;
      std::vector<int> path;
      std::vector<int> via;  // the edge that led to each step
      int cur = static_cast<int>(start);
      std::map<int, std::size_t> seen;
      while (!seen.count(cur)) {
        seen[cur] = path.size();
        path.push_back(cur);
        int next_edge = -1;
        for (std::size_t ei = 0; ei < g.edges.size(); ++ei) {
          const Edge& e = g.edges[ei];
          if (e.to_node == cur && !placed[static_cast<std::size_t>(e.from_node)]) {
            next_edge = static_cast<int>(ei);
            break;
          }
        }
        if (next_edge < 0) break;
        via.push_back(next_edge);
        cur = g.edges[static_cast<std::size_t>(next_edge)].from_node;
      }
      if (!seen.count(cur) || via.size() < path.size() - seen[cur]) continue;
      // path[k..] is the cycle, walked against the edges; print it in data-flow order.
      std::vector<int> cyc(path.begin() + static_cast<long>(seen[cur]), path.end());
      bool again = false;
      for (int c : cyc) again = again || reported.count(c);
      for (int c : cyc) reported.insert(c);
      if (again) continue;
      std::reverse(cyc.begin(), cyc.end());
      std::string text;
      for (int c : cyc) text += g.nodes[static_cast<std::size_t>(c)].id + " -> ";
      text += g.nodes[static_cast<std::size_t>(cyc.front())].id;
      const Edge& closing = g.edges[static_cast<std::size_t>(via[seen[cur]])];
      diags_.error(closing.pos, fmt::format("cycle: {} (graphs must be acyclic)", text));
    }
  }

  std::string file_;
  Diagnostics& diags_;
  toml::table doc_;
  std::vector<std::unique_ptr<toml::table>> override_docs_;
  std::map<std::string, ValueRef> graph_keys_;
  std::vector<NodeDecl> decls_;
  std::map<long, std::set<std::string>> attempted_;  // per node: inputs named in `in` (resolved or not)
  std::map<std::string, std::string> off_reason_;     // nodes left out by their `when`: why
  struct ArgState {
    GraphArg arg;
    bool has_value = false;  // a default, or --arg
    bool reported = false;   // unset, and said so at its first use
  };
  std::vector<ArgState> args_;
};

}  // namespace

namespace detail {
std::optional<std::vector<ParamValue>> validate_params_text(const NodeSpec& spec, std::string_view text,
                                                           const std::string& name, Diagnostics& diags) {
  Loader l(name, diags);
  return l.params_only(spec, text);
}
}  // namespace detail

Result<Override> parse_override(std::string_view text) {
  const std::size_t eq = text.find('=');
  if (eq == std::string_view::npos || eq == 0) {
    return invalid_argument(fmt::format("--set {}: expected node_id.param=value", text));
  }
  return Override{std::string(text.substr(0, eq)), std::string(text.substr(eq + 1))};
}

Result<Override> parse_arg(std::string_view text) {
  const std::size_t eq = text.find('=');
  if (eq == std::string_view::npos || eq == 0) {
    return invalid_argument(fmt::format("--arg {}: expected name=value", text));
  }
  return Override{std::string(text.substr(0, eq)), std::string(text.substr(eq + 1)), Override::Kind::kArg};
}

std::optional<Graph> load_graph_string(std::string_view text, const std::string& name,
                                       const std::vector<Override>& overrides, Diagnostics& diags) {
  Loader l(name, diags);
  return l.load(text, overrides);
}

std::optional<Graph> load_graph_file(const std::string& path, const std::vector<Override>& overrides,
                                     Diagnostics& diags) {
  std::ifstream f(path, std::ios::binary);
  if (!f) {
    diags.error({path, 0, 0}, std::filesystem::exists(path) ? "cannot read the graph file"
                                                           : "no such graph file");
    return std::nullopt;
  }
  std::stringstream ss;
  ss << f.rdbuf();
  return load_graph_string(ss.str(), path, overrides, diags);
}

}  // namespace moodflow
