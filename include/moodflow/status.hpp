// Status and Result<T>: errors are values at every node boundary. An ok Status allocates nothing;
// an error carries a code and a message (allocates; errors are not the steady state).
#pragma once

#include <string>
#include <string_view>
#include <utility>
#include <variant>

namespace moodflow {

enum class StatusCode {
  kOk = 0,
  kInvalidArgument,  // bad parameter, bad input data
  kNotFound,         // missing file, device, key
  kIoError,          // read/write failed
  kUnavailable,      // device busy or gone
  kOutOfRange,       // value outside what the node can handle
  kDataLoss,         // corrupt or truncated input
  kInternal,         // a bug or an exception from a library
  kCancelled,        // stop was requested
  kEndOfStream,      // not an error: the node has nothing more to produce
};

std::string_view to_string(StatusCode code) noexcept;

class [[nodiscard]] Status {
 public:
  Status() noexcept = default;
  Status(StatusCode code, std::string message) : code_(code), message_(std::move(message)) {}

  static Status ok() noexcept { return {}; }
  static Status end_of_stream() { return {StatusCode::kEndOfStream, {}}; }

  bool is_ok() const noexcept { return code_ == StatusCode::kOk; }
  bool is_end_of_stream() const noexcept { return code_ == StatusCode::kEndOfStream; }
  explicit operator bool() const noexcept { return is_ok(); }
  StatusCode code() const noexcept { return code_; }
  const std::string& message() const noexcept { return message_; }
  // "invalid argument: <message>"
  std::string to_string() const;

 private:
  StatusCode code_ = StatusCode::kOk;
  std::string message_;
};

inline Status invalid_argument(std::string m) { return {StatusCode::kInvalidArgument, std::move(m)}; }
inline Status not_found(std::string m) { return {StatusCode::kNotFound, std::move(m)}; }
inline Status io_error(std::string m) { return {StatusCode::kIoError, std::move(m)}; }
inline Status unavailable(std::string m) { return {StatusCode::kUnavailable, std::move(m)}; }
inline Status out_of_range(std::string m) { return {StatusCode::kOutOfRange, std::move(m)}; }
inline Status data_loss(std::string m) { return {StatusCode::kDataLoss, std::move(m)}; }
inline Status internal_error(std::string m) { return {StatusCode::kInternal, std::move(m)}; }

// A value or the Status that explains why there is none.
template <class T>
class [[nodiscard]] Result {
 public:
  Result(T value) : v_(std::move(value)) {}  // NOLINT(google-explicit-constructor)
  Result(Status status) : v_(std::move(status)) {}  // NOLINT(google-explicit-constructor)

  bool is_ok() const noexcept { return v_.index() == 0; }
  explicit operator bool() const noexcept { return is_ok(); }
  T& value() & { return std::get<0>(v_); }
  const T& value() const& { return std::get<0>(v_); }
  T&& value() && { return std::get<0>(std::move(v_)); }
  T* operator->() { return &std::get<0>(v_); }
  const T* operator->() const { return &std::get<0>(v_); }
  T& operator*() & { return value(); }
  const T& operator*() const& { return value(); }
  // The error; an ok Status when there is a value.
  Status status() const { return is_ok() ? Status::ok() : std::get<1>(v_); }

 private:
  std::variant<T, Status> v_;
};

}  // namespace moodflow
