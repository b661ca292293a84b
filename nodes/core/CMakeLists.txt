# Generic nodes for tests, benches and plumbing.
moodflow_add_nodes(
  busy.cpp
  latency_sink.cpp
  null_sink.cpp
  passthrough.cpp
  synthetic_source.cpp
)
