// String forms of the engine's small enums.
#include "moodflow/graph.hpp"
#include "moodflow/node.hpp"
#include "moodflow/params.hpp"
#include "moodflow/status.hpp"

namespace moodflow {

std::string_view to_string(StatusCode code) noexcept {
  switch (code) {
    case StatusCode::kOk: return "ok";
    case StatusCode::kInvalidArgument: return "invalid argument";
    case StatusCode::kNotFound: return "not found";
    case StatusCode::kIoError: return "I/O error";
    case StatusCode::kUnavailable: return "unavailable";
    case StatusCode::kOutOfRange: return "out of range";
    case StatusCode::kDataLoss: return "data loss";
    case StatusCode::kInternal: return "internal error";
    case StatusCode::kCancelled: return "cancelled";
    case StatusCode::kEndOfStream: return "end of stream";
  }
  return "unknown";
}

std::string Status::to_string() const {
  std::string s(moodflow::to_string(code_));
  if (!message_.empty()) {
    s += ": ";
    s += message_;
  }
  return s;
}

std::string_view to_string(ParamType t) noexcept {
  switch (t) {
    case ParamType::kBool: return "bool";
    case ParamType::kInt: return "int";
    case ParamType::kDouble: return "float";
    case ParamType::kString: return "string";
    case ParamType::kPath: return "path";
    case ParamType::kChoice: return "choice";
    case ParamType::kDoubleList: return "float list";
    case ParamType::kStringList: return "string list";
  }
  return "?";
}

std::string_view to_string(RunMode m) noexcept {
  switch (m) {
    case RunMode::kReplay: return "replay";
    case RunMode::kLive: return "live";
    case RunMode::kPaced: return "paced";
  }
  return "?";
}

std::string_view to_string(SyncPolicy p) noexcept {
  switch (p) {
    case SyncPolicy::kExact: return "exact";
    case SyncPolicy::kNearest: return "nearest";
    case SyncPolicy::kLatest: return "latest";
  }
  return "?";
}

std::string_view to_string(EdgePolicy p) noexcept {
  switch (p) {
    case EdgePolicy::kBlock: return "block";
    case EdgePolicy::kDropOldest: return "drop_oldest";
    case EdgePolicy::kLatest: return "latest";
  }
  return "?";
}

}  // namespace moodflow
