// The web server of `moodflow view` and web_monitor (output/model/web_server.hpp): what it refuses and serves
// (decide(), then for real over sockets), a malformed request closing only its own connection, and WebSocket
// clients getting only the newest message while a stalled one neither holds up the others nor the ticks.
#include <gtest/gtest.h>

#include <atomic>
#include <boost/asio/connect.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/websocket.hpp>
#include <chrono>
#include <stdexcept>
#include <string>
#include <thread>
#include <unistd.h>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "moodflow/testing/harness.hpp"
#include "moodflow/types/expression.hpp"
#include "moodflow/types/face.hpp"
#include "moodflow/types/rig.hpp"
#include "output/model/web_server.hpp"

namespace moodflow::web {
namespace {

namespace beast = boost::beast;
namespace http = beast::http;
namespace net = boost::asio;
using tcp = net::ip::tcp;

const std::string kToken = "0123456789abcdef0123456789abcdef";

Site small_site(bool ws = false) {
  Site s;
  s.assets.emplace("/", Asset{"text/html", std::make_shared<const std::string>("<p>page</p>")});
  s.assets.emplace("/lib/a.js", Asset{"text/javascript", std::make_shared<const std::string>("export {}")});
  s.websocket = ws;
  return s;
}

// The loopback address on `port`.
tcp::endpoint local(int port) { return {net::ip::make_address("127.0.0.1"), static_cast<unsigned short>(port)}; }

// Options with the tests' token.
Options with_token() {
  Options o;
  o.token = kToken;
  return o;
}

// One GET on an open connection (any stream: a socket, a beast::tcp_stream): the response.
template <class Stream>
http::response<http::string_body> get_on(Stream& s, int port, const std::string& target, const std::string& host = "") {
  http::request<http::empty_body> req{http::verb::get, target, 11};
  req.set(http::field::host, host.empty() ? "127.0.0.1:" + std::to_string(port) : host);
  http::write(s, req);
  beast::flat_buffer b;
  http::response<http::string_body> res;
  http::read(s, b, res);
  return res;
}

struct Case {
  const char* what;
  std::string method, target, host, origin, cookie;
  bool upgrade;
  int status;
  Decision::Kind kind;
  RequestHead head() const { return {method, target, host, origin, cookie, upgrade}; }
};

TEST(WebServer, DecidesEveryRequestByTokenHostOriginPathAndMethod) {
  const Site site = small_site(true);
  Policy p{&site, kToken, 8710, accepted_hosts("127.0.0.1", 8710)};
  const std::string t = "/?token=" + kToken, c = cookie_name(8710) + "=" + kToken;
  using K = Decision::Kind;
  const Case cases[] = {
      {"the token in the URL", "GET", t, "127.0.0.1:8710", "", "", false, 200, K::kAsset},
      {"localhost", "GET", t, "localhost:8710", "", "", false, 200, K::kAsset},
      {"HEAD", "HEAD", t, "[::1]:8710", "", "", false, 200, K::kAsset},
      {"the cookie", "GET", "/lib/a.js", "127.0.0.1:8710", "", "x=1; " + c, false, 200, K::kAsset},
      {"the page's own origin", "GET", "/lib/a.js", "127.0.0.1:8710", "http://127.0.0.1:8710", c, false, 200, K::kAsset},
      {"no token", "GET", "/", "127.0.0.1:8710", "", "", false, 403, K::kRefused},
      {"a wrong token", "GET", "/?token=0123456789abcdef0123456789abcdeF", "127.0.0.1:8710", "", "", false, 403, K::kRefused},
      {"a token prefix", "GET", "/?token=0123", "127.0.0.1:8710", "", "", false, 403, K::kRefused},
      {"an empty token", "GET", "/?token=", "127.0.0.1:8710", "", "", false, 403, K::kRefused},
      {"another port's cookie", "GET", "/", "127.0.0.1:8710", "", cookie_name(8711) + "=" + kToken, false, 403, K::kRefused},
      {"a rebound DNS name", "GET", t, "evil.example:8710", "", "", false, 403, K::kRefused},
      {"another port in Host", "GET", t, "127.0.0.1:9999", "", "", false, 403, K::kRefused},
      {"no Host", "GET", t, "", "", "", false, 403, K::kRefused},
      {"another origin", "GET", t, "127.0.0.1:8710", "http://evil.example", "", false, 403, K::kRefused},
      {"an https origin", "GET", t, "127.0.0.1:8710", "https://127.0.0.1:8710", "", false, 403, K::kRefused},
      {"..", "GET", "/lib/../../etc/passwd?token=" + kToken, "127.0.0.1:8710", "", "", false, 400, K::kRefused},
      {"percent-encoding", "GET", "/lib/%2e%2e/a.js?token=" + kToken, "127.0.0.1:8710", "", "", false, 400, K::kRefused},
      {"a backslash", "GET", "/lib\\a.js?token=" + kToken, "127.0.0.1:8710", "", "", false, 400, K::kRefused},
      {"//", "GET", "//lib/a.js?token=" + kToken, "127.0.0.1:8710", "", "", false, 400, K::kRefused},
      {"an absolute URL", "GET", "http://127.0.0.1:8710/?token=" + kToken, "127.0.0.1:8710", "", "", false, 400, K::kRefused},
      {"a path not in the site", "GET", "/etc/passwd?token=" + kToken, "127.0.0.1:8710", "", "", false, 404, K::kRefused},
      {"POST", "POST", t, "127.0.0.1:8710", "", "", false, 405, K::kRefused},
      {"/ws not an upgrade", "GET", "/ws?token=" + kToken, "127.0.0.1:8710", "", "", false, 400, K::kRefused},
      {"/ws upgrade", "GET", "/ws?token=" + kToken, "127.0.0.1:8710", "http://127.0.0.1:8710", "", true, 200, K::kWebSocket},
      {"/ws upgrade without Origin", "GET", "/ws?token=" + kToken, "127.0.0.1:8710", "", "", true, 403, K::kRefused},
      {"/ws upgrade without token", "GET", "/ws", "127.0.0.1:8710", "http://127.0.0.1:8710", "", true, 403, K::kRefused},
  };
  for (const Case& k : cases) {
    const Decision d = decide(k.head(), p);
    EXPECT_EQ(d.status, k.status) << k.what << ": " << d.reason;
    EXPECT_EQ(d.kind, k.kind) << k.what;
  }
  EXPECT_TRUE(decide(cases[0].head(), p).set_cookie);
  EXPECT_FALSE(decide(cases[3].head(), p).set_cookie);
  // A site without a WebSocket has no /ws.
  const Site plain = small_site(false);
  Policy q = p;
  q.site = &plain;
  EXPECT_EQ(decide(cases[23].head(), q).status, 404);
  // Bound to every address: any host, on the server's port.
  Policy any = p;
  any.hosts = accepted_hosts("0.0.0.0", 8710);
  EXPECT_EQ(decide({"GET", t, "192.168.1.20:8710", "http://192.168.1.20:8710", ""}, any).status, 200);
  EXPECT_EQ(decide({"GET", t, "192.168.1.20:8710", "http://evil.example:8710", ""}, any).status, 403);
  EXPECT_EQ(decide({"GET", t, "192.168.1.20:80", "", ""}, any).status, 403);
}

TEST(WebServer, RawRequestsParseWithTheServersLimits) {
  const Site site = small_site();
  Policy p{&site, kToken, 8710, accepted_hosts("127.0.0.1", 8710)};
  EXPECT_EQ(decide_raw("GET /?token=" + kToken + " HTTP/1.1\r\nHost: 127.0.0.1:8710\r\n\r\n", p).status, 200);
  EXPECT_EQ(decide_raw("GET / HTTP/1.1\r\nHost: 127.0.0.1:8710\r\n\r\n", p).status, 403);
  EXPECT_EQ(decide_raw("GARBAGE\r\n\r\n", p).status, 400);
  EXPECT_EQ(decide_raw("GET /?token=" + kToken + " HTTP/1.1\r\nHost: 127.0.0.1:8710\r\n", p).status, 400);  // incomplete
  EXPECT_EQ(decide_raw("GET / HTTP/1.1\r\nHost: 127.0.0.1:8710\r\nX: " + std::string(9000, 'a') + "\r\n\r\n", p).status, 400);
  EXPECT_EQ(decide_raw("", p).status, 400);
}

// A blocking HTTP exchange on its own connection: the status and the Set-Cookie header.
std::pair<int, std::string> get(int port, const std::string& target, const std::string& host = "") {
  net::io_context io;
  beast::tcp_stream s(io);
  s.connect(local(port));
  const auto res = get_on(s, port, target, host);
  auto it = res.find(http::field::set_cookie);
  return {res.result_int(), it == res.end() ? "" : std::string(it->value())};
}

TEST(WebServer, ServesTheSiteAndRefusesOverRealSockets) {
  Options o = with_token();
  auto srv = Server::start(small_site(), o);
  ASSERT_TRUE(srv) << srv.status().message();
  const int port = (*srv)->port();
  EXPECT_GT(port, 0);
  EXPECT_EQ((*srv)->url(), "http://127.0.0.1:" + std::to_string(port) + "/?token=" + kToken);
  const auto [ok, cookie] = get(port, "/?token=" + kToken);
  EXPECT_EQ(ok, 200);
  EXPECT_NE(cookie.find(cookie_name(port) + "=" + kToken), std::string::npos);
  EXPECT_NE(cookie.find("HttpOnly"), std::string::npos);
  EXPECT_EQ(get(port, "/").first, 403);
  EXPECT_EQ(get(port, "/?token=" + kToken, "evil.example:" + std::to_string(port)).first, 403);
  EXPECT_EQ(get(port, "/nothing?token=" + kToken).first, 404);
  // A malformed request closes its own connection; a connection opened before it still works afterwards.
  net::io_context io;
  beast::tcp_stream keep(io);
  keep.connect(local(port));
  {
    beast::tcp_stream bad(io);
    bad.connect(local(port));
    net::write(bad, net::buffer(std::string("\x01\x02 NOT HTTP\r\n\r\n")));
    char c;
    beast::error_code ec;
    bad.socket().read_some(net::buffer(&c, 1), ec);
    EXPECT_TRUE(ec) << "the malformed request's connection stays open";
  }
  const auto res = get_on(keep, port, "/lib/a.js?token=" + kToken);
  EXPECT_EQ(res.result_int(), 200);
  EXPECT_EQ(res.body(), "export {}");
  const Counters c = (*srv)->counters();
  EXPECT_EQ(c.bad_requests, 1u);
  EXPECT_EQ(c.refused, 3u);
  // The port in use: a clear error.
  Options same;
  same.port = port;
  auto again = Server::start(small_site(), same);
  ASSERT_FALSE(again);
  EXPECT_NE(again.status().message().find("cannot listen on 127.0.0.1:" + std::to_string(port)), std::string::npos) << again.status().message();
}

// At most 64 connections at once: the 65th is closed at accept (and counted as refused); the ones before it stay
// open and are answered.
TEST(WebServer, ConnectionsOverTheCapAreClosedAtAccept) {
  Options o = with_token();
  auto srv = Server::start(small_site(), o);
  ASSERT_TRUE(srv) << srv.status().message();
  const int port = (*srv)->port();
  net::io_context io;
  std::vector<std::unique_ptr<tcp::socket>> held;
  for (int i = 0; i < 64; ++i) {
    held.push_back(std::make_unique<tcp::socket>(io));
    held.back()->connect(local(port));
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(200));  // the server has accepted them
  tcp::socket extra(io);
  extra.connect(local(port));
  char c;
  beast::error_code ec;
  extra.read_some(net::buffer(&c, 1), ec);
  EXPECT_EQ(ec, net::error::eof) << "the 65th connection is closed: " << ec.message();
  // One of the 64 is still served.
  EXPECT_EQ(get_on(*held.front(), port, "/?token=" + kToken).result_int(), 200);
  EXPECT_EQ((*srv)->counters().refused, 1u);
}

// A WebSocket client on the server's /ws.
struct WsClient {
  net::io_context io;
  beast::websocket::stream<tcp::socket> ws{io};
  WsClient(int port, const std::string& token, int receive_buffer = 0) {
    ws.next_layer().open(tcp::v4());
    if (receive_buffer > 0) ws.next_layer().set_option(net::socket_base::receive_buffer_size(receive_buffer));
    ws.next_layer().connect(local(port));
    ws.set_option(beast::websocket::stream_base::decorator([port](beast::websocket::request_type& r) {
      r.set(http::field::origin, "http://127.0.0.1:" + std::to_string(port));
    }));
    ws.handshake("127.0.0.1:" + std::to_string(port), "/ws?token=" + token);
  }
  // The next message. A closed connection throws beast::system_error; no message within `limit` throws ReadTimeout
  // (and closes the connection), so that a test waiting for a message that never comes fails instead of hanging.
  struct ReadTimeout : std::runtime_error {
    ReadTimeout() : std::runtime_error("no WebSocket message within the time limit") {}
  };
  std::string read(std::chrono::milliseconds limit = std::chrono::seconds(10)) {
    beast::flat_buffer b;
    beast::error_code ec;
    bool done = false;
    ws.async_read(b, [&](beast::error_code e, std::size_t) {
      ec = e;
      done = true;
    });
    io.restart();
    io.run_for(limit);
    if (!done) {
      beast::error_code ignored;
      ws.next_layer().close(ignored);
      io.restart();
      io.run();
      throw ReadTimeout();
    }
    if (ec) throw beast::system_error(ec);
    return beast::buffers_to_string(b.data());
  }
};

TEST(WebServer, EachWebSocketClientGetsTheNewestMessageAndAStalledOneHoldsUpNothing) {
  std::atomic<int> ticks{0};
  Options o = with_token();
  o.tick = std::chrono::milliseconds(5);
  // Every tick a 64 KiB message numbered by the tick: a client that does not read fills its socket in a few.
  o.on_tick = [&](const Counters& c) {
    const int n = ++ticks;
    std::vector<std::shared_ptr<const std::string>> out(1);
    if (c.clients > 0) out[0] = std::make_shared<const std::string>(std::to_string(n) + " " + std::string(64 * 1024, 'x'));
    return out;
  };
  o.greeting = [] { return std::make_shared<const std::string>("hello"); };
  auto srv = Server::start(small_site(true), o);
  ASSERT_TRUE(srv) << srv.status().message();
  const int port = (*srv)->port();
  WsClient stalled(port, kToken, 4096);  // never reads after its handshake (and takes little: a small socket buffer)
  WsClient reader(port, kToken);
  EXPECT_EQ(reader.read(), "hello");
  const auto t0 = std::chrono::steady_clock::now();
  const int ticks0 = ticks.load();
  int last = 0, got = 0;
  while (std::chrono::steady_clock::now() - t0 < std::chrono::seconds(2)) {
    const std::string m = reader.read();
    const int n = std::stoi(m.substr(0, m.find(' ')));
    EXPECT_GT(n, last) << "messages in order, none twice";
    last = n;
    got++;
  }
  const int ticks_now = ticks.load();
  const Counters c = (*srv)->counters();
  // The ticks went on at their rate (5 ms: ~400 in 2 s; at least half of that) while one client stalled, the other
  // client kept receiving, and what the stalled one could not take was skipped and counted, not queued.
  EXPECT_GE(ticks_now - ticks0, 200);
  EXPECT_GE(got, 20);
  EXPECT_GE(last, ticks_now - 50) << "the reader is given recent messages, not a backlog";
  EXPECT_EQ(c.clients, 2);
  EXPECT_GT(c.dropped, static_cast<std::uint64_t>((ticks_now - ticks0) / 2));
  // Without a token, no WebSocket.
  EXPECT_ANY_THROW(WsClient(port, "nope"));
}

// A slow client and two streams: a big message every tick on stream 0 (the frames) and a small one on stream 1 (the
// statistics). Written in turn, so the busy stream cannot starve the other.
TEST(WebServer, ASlowClientStillGetsEveryStream) {
  Options o = with_token();
  o.tick = std::chrono::milliseconds(5);
  std::atomic<int> n{0};
  o.on_tick = [&](const Counters& c) {
    std::vector<std::shared_ptr<const std::string>> out(2);
    if (c.clients == 0) return out;
    const int k = ++n;
    out[0] = std::make_shared<const std::string>("f" + std::to_string(k) + std::string(256 * 1024, 'x'));
    out[1] = std::make_shared<const std::string>("s" + std::to_string(k));
    return out;
  };
  auto srv = Server::start(small_site(true), o);
  ASSERT_TRUE(srv) << srv.status().message();
  WsClient slow((*srv)->port(), kToken, 16 * 1024);
  int frames = 0, stats = 0;
  for (int i = 0; i < 40; ++i) {
    const std::string m = slow.read();
    (m[0] == 'f' ? frames : stats)++;
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  EXPECT_GE(stats, 10) << frames << " frame messages";
  EXPECT_GE(frames, 10) << stats << " statistics messages";
}

// web_monitor through the harness while a page-like client reads: the greeting names the character's head node; each
// state message is one frame's, whole (its channel values, head pose and α all of the frame it names, while the
// node is fed from another thread), frames only move forward, and close() ends the client's connection.
TEST(WebMonitor, APageGetsWholeFramesInOrder) {
  const int port = 43000 + ::getpid() % 10000;
  auto h = testing::NodeHarness::create("web_monitor", fmt::format("port = {}\ntoken = \"{}\"", port, kToken));
  ASSERT_TRUE(h) << h.status().message();
  ASSERT_TRUE((*h)->open().is_ok());
  WsClient page(port, kToken);
  const auto hello = nlohmann::json::parse(page.read());
  EXPECT_EQ(hello["type"], "hello");
  EXPECT_EQ(hello["head_node"], "Head");
  auto names = std::make_shared<const std::vector<std::string>>(std::vector<std::string>{"jawOpen", "eyeBlinkLeft"});
  auto exprs = std::make_shared<const std::vector<std::string>>(std::vector<std::string>{"neutral", "happy"});
  std::thread feed([&] {
    for (int i = 1; i <= 300; ++i) {
      RigFrame r;
      r.valid = true;
      r.names = names;
      r.frame_index = i;
      r.values = {static_cast<float>(i) / 1000.0f, 0.5f};
      ExpressionEstimate e;
      e.valid = true;
      e.names = exprs;
      e.alpha = {1.0f - static_cast<float>(i) / 1000.0f, static_cast<float>(i) / 1000.0f};
      const Timestamp t = i * 10000;
      (*h)->push("channels", Packet::make<RigFrame>(t, std::move(r)));
      (*h)->push("pose", Packet::make<HeadPose>(t, HeadPose{true, static_cast<double>(i), 0, 0, 0, 0, 0}));
      (*h)->push("expression", Packet::make<ExpressionEstimate>(t, std::move(e)));
      if (!(*h)->run().is_ok()) break;
      std::this_thread::sleep_for(std::chrono::milliseconds(2));
    }
  });
  // Until the last frame's state: the newest state is always sent, so it comes (a read times out if it does not).
  int states = 0;
  std::int64_t last = 0;
  while (last < 300) {
    std::string raw;
    try {
      raw = page.read();
    } catch (const WsClient::ReadTimeout&) {
      ADD_FAILURE() << "no state of frame 300 came; the last was frame " << last;
      break;
    }
    const auto m = nlohmann::json::parse(raw);
    if (m["type"] != "state") continue;
    const std::int64_t f = m["frame"];
    EXPECT_GT(f, last);
    last = f;
    EXPECT_NEAR(m["channels"]["values"][0].get<double>(), f / 1000.0, 1e-5) << "frame " << f;
    EXPECT_NEAR(m["head"]["pitch"].get<double>(), static_cast<double>(f), 1e-9) << "frame " << f;
    EXPECT_NEAR(m["expression"]["alpha"][1].get<double>(), f / 1000.0, 1e-5) << "frame " << f;
    states++;
  }
  feed.join();
  EXPECT_GE(states, 10);
  ASSERT_TRUE((*h)->finish().is_ok());
  ASSERT_TRUE((*h)->close().is_ok());
  EXPECT_THROW(for (int i = 0; i < 1000; ++i) page.read(), beast::system_error) << "the page's connection ends at close";
}

}  // namespace
}  // namespace moodflow::web
