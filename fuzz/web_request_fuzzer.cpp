// The web server's request handling that the project owns (output/model/web_server.hpp): any bytes through the
// server's own HTTP parser (Beast, with its limits) and then decide() (token in the query or the cookie, Host and
// Origin, the path rules, the method, WebSocket upgrades). Whatever the bytes, the answer is a decision: an asset of
// the site only with the token, the right Host and a path the site lists; nothing crashes or reads out of bounds.
#include <cstdint>
#include <cstdlib>
#include <string>
#include <string_view>

#include "output/model/web_server.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace moodflow::web;
  static const Site site = [] {
    Site s;
    s.assets.emplace("/", Asset{"text/html", std::make_shared<const std::string>("page")});
    s.assets.emplace("/lib/three.module.js", Asset{"text/javascript", std::make_shared<const std::string>("lib")});
    s.websocket = true;
    return s;
  }();
  static const Policy policy{&site, "0123456789abcdef0123456789abcdef", 8710, accepted_hosts("127.0.0.1", 8710)};
  const std::string_view bytes(reinterpret_cast<const char*>(data), size);
  const Decision d = decide_raw(bytes, policy);
  if (d.kind == Decision::Kind::kAsset) {
    // An asset is only ever one the site lists, and only for a request that carried the token.
    if (d.asset == nullptr || bytes.find(policy.token) == std::string_view::npos) std::abort();
    bool listed = false;
    for (const auto& [url, a] : site.assets) listed = listed || &a == d.asset;
    if (!listed) std::abort();
  }
  if (d.kind == Decision::Kind::kRefused && d.status < 400) std::abort();
  return 0;
}
