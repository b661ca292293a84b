// The VMC/OSC encoder's inputs: channel names (any bytes, also empty or very long, also with NULs), values (any
// float bits: NaN, inf, denormals) and head angles, through vmc_sender (liblo) to a local UDP port nothing listens
// on, in rig and VRM naming.
#include <cstdint>
#include <cstring>
#include <memory>
#include <string>
#include <vector>

#include "moodflow/testing/harness.hpp"
#include "moodflow/types/face.hpp"
#include "moodflow/types/rig.hpp"

namespace {

struct Reader {
  const std::uint8_t* p;
  std::size_t n;
  template <class T>
  T get() {
    T v{};
    if (n >= sizeof(T)) {
      std::memcpy(&v, p, sizeof(T));
      p += sizeof(T), n -= sizeof(T);
    } else {
      n = 0;
    }
    return v;
  }
};

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  Reader r{data, size};
  const bool vrm = (r.get<std::uint8_t>() & 1) != 0;
  // A node per input (open, one frame, close), so nothing outlives the input for LeakSanitizer to miscount.
  auto c = moodflow::testing::NodeHarness::create("vmc_sender", vrm ? "port = 39551\nnames = \"vrm\"" : "port = 39551");
  if (!c || !(*c)->open().is_ok()) std::abort();
  auto& h = *c;
  moodflow::Timestamp t = 0;
  auto names = std::make_shared<std::vector<std::string>>();
  moodflow::RigFrame frame;
  frame.valid = true;
  const int n = r.get<std::uint8_t>() % 64;
  for (int i = 0; i < n && r.n > 0; ++i) {
    const std::size_t len = std::min<std::size_t>(r.get<std::uint8_t>(), r.n);
    names->emplace_back(reinterpret_cast<const char*>(r.p), len);
    r.p += len, r.n -= len;
    frame.values.push_back(r.get<float>());
  }
  frame.names = names;
  moodflow::HeadPose pose{true, r.get<double>(), r.get<double>(), r.get<double>(), 0, 0, 0};
  ++t;
  h->push("channels", moodflow::Packet::make<moodflow::RigFrame>(t, std::move(frame)));
  h->push("pose", moodflow::Packet::make<moodflow::HeadPose>(t, pose));
  (void)h->run();
  (void)h->close();
  return 0;
}
