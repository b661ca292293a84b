// The web server: one I/O thread (Boost.Asio) runs the acceptor, every HTTP connection, every WebSocket and the
// owner's tick. See web_server.hpp for what is served and refused.
#include "output/model/web_server.hpp"

#include <fmt/format.h>

#include <array>
#include <atomic>
#include <cstdio>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/steady_timer.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/websocket.hpp>
#include <fstream>
#include <future>
#include <mutex>
#include <optional>
#include <random>
#include <set>
#include <sstream>
#include <thread>

namespace moodflow::web {

namespace beast = boost::beast;
namespace http = beast::http;
namespace websocket = beast::websocket;
namespace net = boost::asio;
using tcp = net::ip::tcp;

namespace {

constexpr std::size_t kHeaderLimit = 8 * 1024;
constexpr std::size_t kMessageLimit = 4 * 1024;  // what a client may send on the WebSocket (nothing is read from it)
constexpr auto kRequestTimeout = std::chrono::seconds(30);
constexpr std::size_t kStreams = 4;
constexpr int kSendBuffer = 32 * 1024;  // per WebSocket client (the kernel doubles it)
constexpr int kMaxConnections = 64;     // HTTP and WebSocket connections at once; more are closed at accept  // latest-only streams per client (state, stats, ...)

bool ieq(std::string_view a, std::string_view b) {
  if (a.size() != b.size()) return false;
  for (std::size_t i = 0; i < a.size(); ++i) {
    if (std::tolower(static_cast<unsigned char>(a[i])) != std::tolower(static_cast<unsigned char>(b[i]))) return false;
  }
  return true;
}

// Constant-time comparison (a token is not found one character at a time).
bool same_secret(std::string_view a, std::string_view b) {
  if (a.size() != b.size() || a.empty()) return false;
  unsigned char d = 0;
  for (std::size_t i = 0; i < a.size(); ++i) d |= static_cast<unsigned char>(a[i] ^ b[i]);
  return d == 0;
}

// The value of `key` in a query string (a=1&b=2), if present.
std::optional<std::string_view> query_value(std::string_view query, std::string_view key) {
  while (!query.empty()) {
    const std::size_t amp = query.find('&');
    const std::string_view pair = query.substr(0, amp);
    const std::size_t eq = pair.find('=');
    if (pair.substr(0, eq) == key) return eq == std::string_view::npos ? std::string_view{} : pair.substr(eq + 1);
    if (amp == std::string_view::npos) break;
    query.remove_prefix(amp + 1);
  }
  return std::nullopt;
}

// The value of cookie `name` in a Cookie header (a=1; b=2), if present.
std::optional<std::string_view> cookie_value(std::string_view header, std::string_view name) {
  while (!header.empty()) {
    const std::size_t semi = header.find(';');
    std::string_view pair = header.substr(0, semi);
    while (!pair.empty() && pair.front() == ' ') pair.remove_prefix(1);
    const std::size_t eq = pair.find('=');
    if (eq != std::string_view::npos && pair.substr(0, eq) == name) return pair.substr(eq + 1);
    if (semi == std::string_view::npos) break;
    header.remove_prefix(semi + 1);
  }
  return std::nullopt;
}

Decision refuse(int status, std::string reason) {
  Decision d;
  d.status = status;
  d.reason = std::move(reason);
  return d;
}

}  // namespace

std::string content_type_of(std::string_view path) {
  static const std::array<std::pair<std::string_view, std::string_view>, 11> kTypes{{
      {".html", "text/html; charset=utf-8"},
      {".js", "text/javascript; charset=utf-8"},
      {".mjs", "text/javascript; charset=utf-8"},
      {".css", "text/css; charset=utf-8"},
      {".json", "application/json"},
      {".glb", "model/gltf-binary"},
      {".vrm", "model/gltf-binary"},
      {".gltf", "model/gltf+json"},
      {".wav", "audio/wav"},
      {".png", "image/png"},
      {".svg", "image/svg+xml"},
  }};
  for (const auto& [ext, type] : kTypes) {
    if (path.size() >= ext.size() && ieq(path.substr(path.size() - ext.size()), ext)) return std::string(type);
  }
  return "application/octet-stream";
}

Result<Asset> file_asset(const std::string& path, std::string content_type) {
  std::ifstream f(path, std::ios::binary);
  if (!f) return io_error(fmt::format("{}: cannot read", path));
  std::ostringstream ss;
  ss << f.rdbuf();
  if (f.bad()) return io_error(fmt::format("{}: read error", path));
  return Asset{content_type.empty() ? content_type_of(path) : std::move(content_type), std::make_shared<const std::string>(std::move(ss).str())};
}

std::string cookie_name(int port) { return fmt::format("moodflow_token_{}", port); }

std::string random_token() {
  std::random_device rd;
  std::string t;
  for (int i = 0; i < 4; ++i) t += fmt::format("{:08x}", static_cast<std::uint32_t>(rd()));
  return t;
}

bool is_loopback(const std::string& bind) { return bind == "127.0.0.1" || bind == "localhost" || bind == "::1"; }

std::vector<std::string> accepted_hosts(const std::string& bind, int port) {
  if (bind == "0.0.0.0" || bind == "::") return {};
  std::vector<std::string> h;
  if (is_loopback(bind)) {
    for (const char* name : {"127.0.0.1", "localhost", "[::1]"}) h.push_back(fmt::format("{}:{}", name, port));
  } else {
    h.push_back(fmt::format("{}:{}", bind.find(':') != std::string::npos ? "[" + bind + "]" : bind, port));
  }
  return h;
}

Decision decide(const RequestHead& r, const Policy& p) {
  if (r.method != "GET" && r.method != "HEAD") return refuse(405, "only GET and HEAD");
  // Host: the server as the browser reached it (a rebound DNS name is refused).
  bool host_ok = false;
  if (p.hosts.empty()) {
    const std::string suffix = fmt::format(":{}", p.port);
    host_ok = r.host.size() > suffix.size() && r.host.substr(r.host.size() - suffix.size()) == suffix;
  } else {
    for (const auto& h : p.hosts) host_ok = host_ok || ieq(r.host, h);
  }
  if (!host_ok) return refuse(403, "Host is not this server");
  if (!r.origin.empty() || r.upgrade) {
    bool origin_ok = false;
    if (r.origin.size() > 7 && r.origin.substr(0, 7) == "http://") {
      const std::string_view o = r.origin.substr(7);
      origin_ok = p.hosts.empty() ? ieq(o, r.host) : false;
      for (const auto& h : p.hosts) origin_ok = origin_ok || ieq(o, h);
    }
    if (!origin_ok) return refuse(403, "Origin is not this server's page");
  }
  const std::string_view target = r.target;
  if (target.empty() || target.front() != '/') return refuse(400, "the target is not a path");
  const std::size_t q = target.find('?');
  const std::string_view path = target.substr(0, q);
  const std::string_view query = q == std::string_view::npos ? std::string_view{} : target.substr(q + 1);
  for (char ch : path) {
    if (ch == '%' || ch == '\\' || ch == '\0' || static_cast<unsigned char>(ch) < 0x20) return refuse(400, "the path has a character not allowed");
  }
  if (path.find("..") != std::string_view::npos || path.find("//") != std::string_view::npos) return refuse(400, "the path leaves the site");
  // The token: in the URL, or the cookie the page got when it was opened with it.
  const auto in_url = query_value(query, "token");
  const auto in_cookie = cookie_value(r.cookie, cookie_name(p.port));
  const bool url_ok = in_url && same_secret(*in_url, p.token);
  if (!url_ok && !(in_cookie && same_secret(*in_cookie, p.token))) return refuse(403, "no valid token");
  Decision d;
  d.status = 200;
  d.set_cookie = url_ok;
  if (path == "/ws") {
    if (p.site == nullptr || !p.site->websocket || !r.upgrade) return refuse(p.site && p.site->websocket ? 400 : 404, "not a WebSocket upgrade");
    d.kind = Decision::Kind::kWebSocket;
    return d;
  }
  if (p.site == nullptr) return refuse(404, "no such page");
  const auto it = p.site->assets.find(path);
  if (it == p.site->assets.end()) return refuse(404, "no such page");
  d.kind = Decision::Kind::kAsset;
  d.asset = &it->second;
  return d;
}

namespace {

// A request head's fields as decide() reads them.
std::string_view sv(beast::string_view s) { return {s.data(), s.size()}; }

template <class Request>
RequestHead head_of(const Request& req) {
  RequestHead h;
  h.method = sv(req.method_string());
  h.target = sv(req.target());
  if (auto it = req.find(http::field::host); it != req.end()) h.host = sv(it->value());
  if (auto it = req.find(http::field::origin); it != req.end()) h.origin = sv(it->value());
  if (auto it = req.find(http::field::cookie); it != req.end()) h.cookie = sv(it->value());
  h.upgrade = websocket::is_upgrade(req);
  return h;
}

}  // namespace

Decision decide_raw(std::string_view bytes, const Policy& policy) {
  http::request_parser<http::empty_body> parser;
  parser.header_limit(kHeaderLimit);
  parser.eager(false);
  beast::error_code ec;
  std::size_t used = 0;
  while (!parser.is_header_done() && used < bytes.size()) {
    const std::size_t n = parser.put(net::buffer(bytes.data() + used, bytes.size() - used), ec);
    if (ec || n == 0) break;
    used += n;
  }
  if (ec || !parser.is_header_done()) return refuse(400, ec ? ec.message() : "the head is incomplete");
  return decide(head_of(parser.get()), policy);
}

// --- the server ---

class WsSession;

struct Server::Impl {
  Impl(Site s, Options o) : site(std::move(s)), opt(std::move(o)), acceptor(ioc), timer(ioc), backoff(ioc) {}

  // Declared before the io_context, so that the sessions it destroys last can still count themselves out.
  std::atomic<int> open_connections{0};  // HTTP and WebSocket connections now (capped: kMaxConnections)
  Site site;
  Options opt;
  Policy policy;
  net::io_context ioc;
  tcp::acceptor acceptor;
  net::steady_timer timer;
  net::steady_timer backoff;  // after a failed accept
  std::atomic<bool> tick_error_said{false};
  std::thread thread;
  std::set<std::shared_ptr<WsSession>> sessions;  // the I/O thread's
  mutable std::mutex mu;
  Counters counts;  // under mu

  void count(std::uint64_t Counters::*field) {
    std::lock_guard lk(mu);
    counts.*field += 1;
  }
  void accept();
  void tick();
  void broadcast(std::size_t stream, const std::shared_ptr<const std::string>& m);
  void add(const std::shared_ptr<WsSession>& s);
  void remove(const std::shared_ptr<WsSession>& s);
};

class WsSession : public std::enable_shared_from_this<WsSession> {
 public:
  WsSession(tcp::socket&& socket, Server::Impl* srv) : ws_(std::move(socket)), srv_(srv) { srv_->open_connections++; }
  ~WsSession() { srv_->open_connections--; }

  template <class Request>
  void start(const Request& req) {
    beast::get_lowest_layer(ws_).expires_never();
    // A small send buffer: a tab that stops reading holds a few messages in the kernel, not seconds of old states
    // (the kernel's default grows to megabytes), so what it gets when it reads again is the newest.
    beast::error_code ec;
    beast::get_lowest_layer(ws_).socket().set_option(net::socket_base::send_buffer_size(kSendBuffer), ec);
    // A client that answers no ping for 20 s (a stopped browser) is closed.
    auto timeouts = websocket::stream_base::timeout::suggested(beast::role_type::server);
    timeouts.idle_timeout = std::chrono::seconds(20);
    timeouts.keep_alive_pings = true;
    ws_.set_option(timeouts);
    ws_.read_message_max(kMessageLimit);
    ws_.async_accept(req, [self = shared_from_this()](beast::error_code ec) {
      if (ec) return;
      self->srv_->add(self);
      if (self->srv_->opt.greeting) {
        try {
          if (auto g = self->srv_->opt.greeting()) self->send(kStreams - 1, std::move(g));
        } catch (const std::exception& e) {
          std::fprintf(stderr, "warning: web server: no greeting: %s\n", e.what());
        }
      }
      self->read();
    });
  }

  // Latest only: a client still writing gets the newest message of each stream after it.
  void send(std::size_t stream, std::shared_ptr<const std::string> m) {
    if (closed_) return;
    if (writing_) {
      if (pending_[stream]) srv_->count(&Counters::dropped);
      pending_[stream] = std::move(m);
      return;
    }
    write(std::move(m));
  }

  void close() {
    if (closed_) return;
    closed_ = true;
    beast::error_code ec;
    beast::get_lowest_layer(ws_).socket().shutdown(tcp::socket::shutdown_both, ec);
    beast::get_lowest_layer(ws_).socket().close(ec);
  }

 private:
  void write(std::shared_ptr<const std::string> m) {
    writing_ = true;
    ws_.text(true);
    const std::string& body = *m;
    ws_.async_write(net::buffer(body), [self = shared_from_this(), m = std::move(m)](beast::error_code ec, std::size_t) {
      self->writing_ = false;
      if (ec) {
        self->srv_->remove(self);
        return;
      }
      self->srv_->count(&Counters::sent);
      // Round robin over the streams, so that a busy one (the frames) cannot starve the others (the statistics).
      for (std::size_t k = 1; k <= kStreams; ++k) {
        const std::size_t i = (self->last_ + k) % kStreams;
        if (self->pending_[i]) {
          self->last_ = i;
          self->write(std::exchange(self->pending_[i], nullptr));
          return;
        }
      }
    });
  }
  void read() {
    ws_.async_read(buffer_, [self = shared_from_this()](beast::error_code ec, std::size_t) {
      if (ec) {
        self->srv_->remove(self);
        return;
      }
      self->buffer_.consume(self->buffer_.size());  // the page sends nothing the server needs
      self->read();
    });
  }

  websocket::stream<beast::tcp_stream> ws_;
  Server::Impl* srv_;
  beast::flat_buffer buffer_;
  std::array<std::shared_ptr<const std::string>, kStreams> pending_;
  std::size_t last_ = 0;  // the stream written last
  bool writing_ = false;
  bool closed_ = false;
};

class HttpSession : public std::enable_shared_from_this<HttpSession> {
 public:
  HttpSession(tcp::socket&& socket, Server::Impl* srv) : stream_(std::move(socket)), srv_(srv) { srv_->open_connections++; }
  ~HttpSession() { srv_->open_connections--; }

  void read() {
    parser_.emplace();
    parser_->header_limit(kHeaderLimit);
    parser_->body_limit(0);
    stream_.expires_after(kRequestTimeout);
    http::async_read(stream_, buffer_, *parser_, [self = shared_from_this()](beast::error_code ec, std::size_t) { self->on_read(ec); });
  }

 private:
  void on_read(beast::error_code ec) {
    if (ec) {
      if (ec != http::error::end_of_stream && ec != beast::error::timeout && ec != net::error::operation_aborted)
        srv_->count(&Counters::bad_requests);
      close();
      return;
    }
    auto req = parser_->release();
    const Decision d = decide(head_of(req), srv_->policy);
    if (d.kind == Decision::Kind::kWebSocket) {
      srv_->count(&Counters::requests);
      std::make_shared<WsSession>(stream_.release_socket(), srv_)->start(req);
      return;
    }
    auto res = std::make_shared<http::response<http::string_body>>();
    res->version(req.version());
    res->set(http::field::server, "moodflow");
    res->set(http::field::cache_control, "no-store");
    res->set("X-Content-Type-Options", "nosniff");
    res->set("X-Frame-Options", "DENY");
    res->set("Referrer-Policy", "no-referrer");
    if (d.kind == Decision::Kind::kAsset) {
      srv_->count(&Counters::requests);
      res->result(http::status::ok);
      res->set(http::field::content_type, d.asset->content_type);
      if (d.set_cookie)
        res->set(http::field::set_cookie, fmt::format("{}={}; Path=/; HttpOnly; SameSite=Strict", cookie_name(srv_->policy.port), srv_->policy.token));
      if (req.method() != http::verb::head) res->body() = *d.asset->bytes;
      res->content_length(d.asset->bytes->size());
      res->keep_alive(req.keep_alive());
    } else {
      srv_->count(&Counters::refused);
      res->result(static_cast<http::status>(d.status));
      res->set(http::field::content_type, "text/plain; charset=utf-8");
      res->body() = d.reason + "\n";
      res->prepare_payload();
      res->keep_alive(false);
    }
    stream_.expires_after(kRequestTimeout);
    http::async_write(stream_, *res, [self = shared_from_this(), res](beast::error_code wec, std::size_t) {
      if (wec || !res->keep_alive()) {
        self->close();
        return;
      }
      self->read();
    });
  }
  void close() {
    beast::error_code ec;
    stream_.socket().shutdown(tcp::socket::shutdown_send, ec);
  }

  beast::tcp_stream stream_;
  beast::flat_buffer buffer_{kHeaderLimit};
  std::optional<http::request_parser<http::empty_body>> parser_;
  Server::Impl* srv_;
};

void Server::Impl::accept() {
  acceptor.async_accept([this](beast::error_code ec, tcp::socket socket) {
    if (!acceptor.is_open()) return;
    if (ec) {
      // Out of descriptors (EMFILE), say: wait a little instead of failing again at once in a loop.
      backoff.expires_after(std::chrono::milliseconds(100));
      backoff.async_wait([this](beast::error_code) { accept(); });
      return;
    }
    if (open_connections.load() >= kMaxConnections) {
      beast::error_code ignored;
      socket.close(ignored);  // over the cap: this connection only
      count(&Counters::refused);
    } else {
      std::make_shared<HttpSession>(std::move(socket), this)->read();
    }
    accept();
  });
}

void Server::Impl::tick() {
  timer.expires_after(opt.tick);
  timer.async_wait([this](beast::error_code ec) {
    if (ec || !acceptor.is_open()) return;
    Counters now;
    {
      std::lock_guard lk(mu);
      now = counts;
    }
    std::vector<std::shared_ptr<const std::string>> messages;
    try {
      messages = opt.on_tick(now);
    } catch (const std::exception& e) {
      // The owner's formatting failed (memory, say): this tick sends nothing; the server and the graph go on.
      if (!tick_error_said.exchange(true)) std::fprintf(stderr, "warning: web server: a tick failed: %s\n", e.what());
    }
    for (std::size_t i = 0; i < messages.size() && i + 1 < kStreams; ++i) {
      if (messages[i]) broadcast(i, messages[i]);
    }
    tick();
  });
}

void Server::Impl::broadcast(std::size_t stream, const std::shared_ptr<const std::string>& m) {
  for (const auto& s : sessions) s->send(stream, m);
}

void Server::Impl::add(const std::shared_ptr<WsSession>& s) {
  sessions.insert(s);
  std::lock_guard lk(mu);
  counts.clients = static_cast<int>(sessions.size());
  counts.connections++;
}

void Server::Impl::remove(const std::shared_ptr<WsSession>& s) {
  s->close();
  sessions.erase(s);
  std::lock_guard lk(mu);
  counts.clients = static_cast<int>(sessions.size());
}

Result<std::unique_ptr<Server>> Server::start(Site site, Options options) {
  auto impl = std::make_unique<Impl>(std::move(site), std::move(options));
  beast::error_code ec;
  const auto address = net::ip::make_address(impl->opt.bind == "localhost" ? "127.0.0.1" : impl->opt.bind, ec);
  if (ec) return invalid_argument(fmt::format("'{}' is not an IP address to listen on", impl->opt.bind));
  const tcp::endpoint ep(address, static_cast<unsigned short>(impl->opt.port));
  impl->acceptor.open(ep.protocol(), ec);
  if (!ec) impl->acceptor.set_option(net::socket_base::reuse_address(true), ec);
  if (!ec) impl->acceptor.bind(ep, ec);
  if (!ec) impl->acceptor.listen(net::socket_base::max_listen_connections, ec);
  if (ec) {
    return io_error(fmt::format("cannot listen on {}:{}: {}{}", impl->opt.bind, impl->opt.port, ec.message(),
                                ec == net::error::address_in_use ? " (another program has it; port 0 picks a free one)" : ""));
  }
  const int port = impl->acceptor.local_endpoint().port();
  impl->policy.site = &impl->site;
  impl->policy.token = impl->opt.token.empty() ? random_token() : impl->opt.token;
  impl->policy.port = port;
  impl->policy.hosts = accepted_hosts(impl->opt.bind, port);
  impl->accept();
  if (impl->opt.on_tick) impl->tick();
  impl->thread = std::thread([raw = impl.get()] { raw->ioc.run(); });
  return std::unique_ptr<Server>(new Server(std::move(impl)));
}

Server::Server(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}

Server::~Server() {
  // Close the acceptor and every WebSocket on the I/O thread (the pages see the connection end and reconnect to
  // the next run), then stop it; what is still pending is destroyed with the io_context.
  std::promise<void> closed;
  net::post(impl_->ioc, [impl = impl_.get(), &closed] {
    beast::error_code ec;
    impl->acceptor.close(ec);
    impl->timer.cancel();
    impl->backoff.cancel();
    for (const auto& s : impl->sessions) s->close();
    impl->sessions.clear();
    closed.set_value();
  });
  closed.get_future().wait_for(std::chrono::seconds(2));
  impl_->ioc.stop();
  if (impl_->thread.joinable()) impl_->thread.join();
}

int Server::port() const { return impl_->policy.port; }
const std::string& Server::token() const { return impl_->policy.token; }

std::string Server::url(std::string_view query) const {
  const std::string host = impl_->opt.bind == "0.0.0.0" || impl_->opt.bind == "::" ? "127.0.0.1" : impl_->opt.bind;
  return fmt::format("http://{}:{}/?token={}{}{}", host.find(':') != std::string::npos ? "[" + host + "]" : host, port(), token(),
                     query.empty() ? "" : "&", query);
}

Counters Server::counters() const {
  std::lock_guard lk(impl_->mu);
  return impl_->counts;
}

}  // namespace moodflow::web
