// Nodes that exist only in the test binary: joins that compute on their inputs, sinks that record what
// they got (in TestStore), and nodes that fail in controlled ways.
#pragma once

#include <map>
#include <mutex>
#include <string>
#include <vector>

#include "moodflow/packet.hpp"

namespace moodflow::test {

struct TestFrame {
  int v = 0;
};

struct Record {
  Timestamp ts;
  std::uint64_t value;
  std::uint64_t index;
};

class TestStore {
 public:
  static TestStore& get();
  void clear();
  void add(const std::string& key, Record r);
  std::vector<Record> records(const std::string& key);
  void closed(const std::string& key);
  int close_count(const std::string& key);
  void opened(const std::string& key);
  int open_count(const std::string& key);

 private:
  std::mutex mu_;
  std::map<std::string, std::vector<Record>> records_;
  std::map<std::string, int> closes_, opens_;
};

}  // namespace moodflow::test

MOODFLOW_PACKET_TYPE(moodflow::test::TestFrame, "TestFrame");
