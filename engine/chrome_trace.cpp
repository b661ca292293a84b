// The Chrome trace JSON writer (see chrome_trace.hpp).
#include "chrome_trace.hpp"

#include <fmt/format.h>
#include <cerrno>
#include <cstdio>
#include <cstring>

namespace moodflow::detail {

TraceBuffer* TraceBuffers::add(std::string thread_name, std::size_t capacity) {
  auto b = std::make_unique<TraceBuffer>();
  b->name = std::move(thread_name);
  b->events.reserve(capacity);
  std::lock_guard lk(mu_);
  buffers_.push_back(std::move(b));
  return buffers_.back().get();
}

std::uint64_t TraceBuffers::lost() const {
  std::lock_guard lk(mu_);
  std::uint64_t n = 0;
  for (const auto& b : buffers_) n += b->lost;
  return n;
}

Status TraceBuffers::write(const std::string& path, const Graph& g, std::int64_t t_start, double unit_ns) const {
  std::lock_guard lk(mu_);
  std::FILE* f = std::fopen(path.c_str(), "w");
  if (f == nullptr) return io_error(fmt::format("cannot write the trace file: {}", std::strerror(errno)));
  std::fputs("{\"displayTimeUnit\":\"ns\",\"traceEvents\":[\n", f);
  bool first = true;
  auto sep = [&] {
    if (!first) std::fputs(",\n", f);
    first = false;
  };
  for (std::size_t tid = 0; tid < buffers_.size(); ++tid) {
    sep();
    std::fprintf(f, R"({"name":"thread_name","ph":"M","pid":1,"tid":%zu,"args":{"name":"%s"}})", tid + 1,
                 buffers_[tid]->name.c_str());
  }
  for (std::size_t tid = 0; tid < buffers_.size(); ++tid) {
    for (const auto& ev : buffers_[tid]->events) {
      const bool fin = ev.node < 0;
      const auto& gn = g.nodes[static_cast<std::size_t>(fin ? -ev.node - 1 : ev.node)];
      sep();
      std::fprintf(f, R"({"name":"%s%s","cat":"%s","ph":"X","pid":1,"tid":%zu,"ts":%.3f,"dur":%.3f)", gn.id.c_str(),
                   fin ? " finish" : "", gn.spec->type.c_str(), tid + 1,
                   static_cast<double>(ev.start - t_start) * unit_ns / 1000.0,
                   static_cast<double>(ev.duration) * unit_ns / 1000.0);
      if (ev.ts != ts::kUnset) std::fprintf(f, R"(,"args":{"media_ts_us":%lld})", static_cast<long long>(ev.ts));
      std::fputs("}", f);
    }
  }
  std::fputs("\n]}\n", f);
  if (std::fclose(f) != 0) return io_error("writing the trace file failed");
  return Status::ok();
}

}  // namespace moodflow::detail
