// The viewer's and the live monitor's web server (issue #18): a page, its assets and a WebSocket, on 127.0.0.1 by
// default, from Boost.Beast (Debian's libboost-dev; header-only over Boost.Asio). Beast was chosen over civetweb,
// libwebsockets and websocketpp because the server needs per-client control of what is written (a client still
// busy with one message gets only the newest one after it; the ones it skips are counted) without a thread per
// client, and Beast's asynchronous writes on one I/O thread give exactly that; its HTTP parser is the one Boost
// maintains and fuzzes.
//
// Security: every request and WebSocket upgrade needs the run's token (`?token=` in the URL, or the cookie the page
// is given when it is opened with it); the Host header must name the server as the browser reached it (127.0.0.1,
// localhost or [::1] with its port, when bound to the loopback) and an Origin header, where a browser sends one,
// the same (DNS rebinding); only the assets the site lists are served (held in memory, so no request reaches the
// file system), and a path with `..`, `%`, `\` or `//` is refused; only GET and HEAD. A malformed request, an
// oversized head or a body closes that connection only. decide() is the part of it the project owns, and the fuzz
// target's (fuzz/web_request_fuzzer.cpp).
#pragma once

#include <chrono>
#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "moodflow/status.hpp"

namespace moodflow::web {

struct Asset {
  std::string content_type;
  std::shared_ptr<const std::string> bytes;
};

// What a server answers: URL paths ("/", "/lib/three.module.js") and, with `websocket`, upgrades at "/ws".
struct Site {
  std::map<std::string, Asset, std::less<>> assets;
  bool websocket = false;
};

// A site asset from a file (read now, whole). Errors name the file.
Result<Asset> file_asset(const std::string& path, std::string content_type = "");
// The MIME type of a file name by its extension (.html, .js, .css, .glb, .gltf, .vrm, .wav, .json, .png, .svg).
std::string content_type_of(std::string_view path);

// --- the request decision (no sockets) ---
struct RequestHead {
  std::string_view method, target, host, origin, cookie;
  bool upgrade = false;  // a WebSocket upgrade request
};
struct Policy {
  const Site* site = nullptr;
  std::string token;
  int port = 0;
  // The Host values accepted ("127.0.0.1:PORT", ...); empty: any host with ":PORT" (bound to every address).
  std::vector<std::string> hosts;
};
struct Decision {
  enum class Kind { kAsset, kWebSocket, kRefused };
  Kind kind = Kind::kRefused;
  int status = 400;
  std::string reason;                    // for a refusal
  const Asset* asset = nullptr;          // kAsset
  bool set_cookie = false;               // the token came in the URL: give the page its cookie
};
Decision decide(const RequestHead& head, const Policy& policy);
// The raw bytes of one request head through the server's own parser (Beast, with the server's limits), then
// decide(): what the fuzz target drives. A head that does not parse is a 400.
Decision decide_raw(std::string_view bytes, const Policy& policy);
// The cookie that carries the token for a server on `port`.
std::string cookie_name(int port);
// 128 random bits as 32 hex digits (std::random_device: the kernel's getrandom).
std::string random_token();
// Is `bind` this machine's loopback (127.0.0.1, localhost, ::1)? Anything else is said at start.
bool is_loopback(const std::string& bind);
// The Host values a server bound to `bind` on `port` accepts (see Policy::hosts).
std::vector<std::string> accepted_hosts(const std::string& bind, int port);

struct Counters {
  int clients = 0;                     // WebSocket clients now
  std::uint64_t connections = 0;       // WebSocket clients so far
  std::uint64_t requests = 0;          // HTTP requests answered (assets and upgrades)
  std::uint64_t refused = 0;           // requests refused (token, host, origin, path, method)
  std::uint64_t bad_requests = 0;      // connections closed on a malformed request
  std::uint64_t sent = 0;              // WebSocket messages written
  std::uint64_t dropped = 0;           // ... skipped for a client still writing an earlier one (it got a newer one)
};

struct Options {
  std::string bind = "127.0.0.1";
  int port = 0;       // 0: a free port
  std::string token;  // empty: random_token()
  // Called on the server's thread every `tick` with the server's counters (Counters, below); what it returns (per
  // stream: index 0, 1, 2) goes to every WebSocket client; a null message sends nothing on that stream.
  std::chrono::milliseconds tick{20};
  std::function<std::vector<std::shared_ptr<const std::string>>(const Counters&)> on_tick;
  // The first message every new WebSocket client gets (called on the server's thread at each connection).
  std::function<std::shared_ptr<const std::string>()> greeting;
};


class Server {
 public:
  // Binds, listens and starts the server's thread. Errors say what failed (a port in use, an address that is not
  // this machine's).
  static Result<std::unique_ptr<Server>> start(Site site, Options options);
  ~Server();  // stops: closes every connection, joins the thread
  Server(const Server&) = delete;
  Server& operator=(const Server&) = delete;

  int port() const;
  const std::string& token() const;
  // "http://127.0.0.1:PORT/?token=...", plus `query` ("t=2.5") when given.
  std::string url(std::string_view query = {}) const;
  Counters counters() const;

  struct Impl;

 private:
  explicit Server(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace moodflow::web
