// The web bridge (see web_bridge.h).
//
// Threading: libwebsockets runs on a thread of its own. Debian's libwebsockets 4.1.6 is built
// without LWS_WITH_EXTERNAL_POLL, so its sockets cannot join serve's poll() set; and its TLS
// layer may hold decrypted bytes that no poll() would report, which its own loop services. The
// thread only moves bytes: a complete message is put on a queue and an eventfd (in the server's
// poll() set) wakes the server thread, which parses and runs it as it does a UDP datagram; a
// body goes the other way through a queue and lws_cancel_service, which wakes the lws loop at
// once (LWS_CALLBACK_EVENT_WAIT_CANCELLED). Neither side waits for the other beyond a short
// lock, so the hop costs a wake-up each way (measured: docs/serve.md).
#include "serve/web_bridge.h"

#include <arpa/inet.h>
#include <ifaddrs.h>
#include <libwebsockets.h>
#include <net/if.h>
#include <netdb.h>
#include <sys/eventfd.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <deque>
#include <map>
#include <mutex>
#include <thread>

#include <nlohmann/json.hpp>

#include "core/error.h"
#include "serve/web_cert.h"
#include "serve/web_files.h"

namespace ap::serve {

WebReceiver::WebReceiver(std::size_t max_message, double max_rate)
    : max_message_(max_message), max_rate_(max_rate), tokens_(max_rate) {}

WebReceiver::Result WebReceiver::Receive(const char* data, std::size_t size, bool final,
                                         bool binary, double now_s) {
  if (!in_message_) message_.clear();
  in_message_ = !final;
  if (size > max_message_ - std::min(max_message_, message_.size())) {
    in_message_ = false;
    message_.clear();
    return Result::kTooBig;
  }
  message_.append(data, size);
  if (!final) return Result::kPending;
  tokens_ = std::min(max_rate_, tokens_ + std::max(0.0, now_s - last_s_) * max_rate_);
  last_s_ = std::max(last_s_, now_s);
  if (tokens_ < 1) return Result::kRateLimited;
  tokens_ -= 1;
  return binary ? Result::kBinary : Result::kText;
}

std::string BodyMessage(const std::string& user, const BodyPose& body, Coords coords) {
  std::string s = "{\"v\":1,\"type\":\"body\",\"user\":" + nlohmann::json(user).dump();
  char b[64];
  std::snprintf(b, sizeof b, ",\"t\":%.6f,\"tracking\":%s,\"positions\":[", body.time,
                body.tracking ? "true" : "false");
  s += b;
  for (std::size_t j = 0; j < body.position.size(); ++j) {
    const Vec3 p = ConvertPosition(coords, body.position[j]);
    std::snprintf(b, sizeof b, "%s%.5f,%.5f,%.5f", j ? "," : "", p.x(), p.y(), p.z());
    s += b;
  }
  return s + "]}";
}

namespace {

constexpr std::size_t kMaxQueuedBodies = 4;  // per connection; older ones are dropped
constexpr long kMaxLogged = 10;              // log lines of each kind of refusal

// libwebsockets logs through one process-wide function: its errors go to stderr, and while a
// bridge starts they are also collected for the error message.
std::mutex g_lws_log_mutex;
std::string* g_lws_log = nullptr;
void LwsLog(int, const char* line) {
  std::lock_guard<std::mutex> lock(g_lws_log_mutex);
  std::string s = line;
  while (!s.empty() && (s.back() == '\n' || s.back() == ' ')) s.pop_back();
  if (g_lws_log) {
    *g_lws_log += (g_lws_log->empty() ? "" : "; ") + s;
  } else {
    std::fprintf(stderr, "serve: libwebsockets: %s\n", s.c_str());
  }
}

std::string AddressText(const sockaddr_in& a) {
  char ip[INET_ADDRSTRLEN] = "?";
  inet_ntop(AF_INET, &a.sin_addr, ip, sizeof ip);
  return std::string(ip) + ":" + std::to_string(ntohs(a.sin_port));
}

// A header's value ("" when absent or over 255 bytes).
std::string Header(lws* wsi, lws_token_indexes h) {
  char b[256] = "";
  return lws_hdr_copy(wsi, b, sizeof b, h) < 0 ? std::string() : std::string(b);
}

// Whether a WebSocket's Origin is a page of the server it connects to: the origin's host and
// port, after its scheme, are the request's Host (compared without case). No Origin (not a
// browser) passes: only browsers are made to send one, and they cannot leave it out.
bool SameOrigin(const std::string& origin, const std::string& host) {
  if (origin.empty()) return true;
  const std::size_t scheme = origin.find("://");
  if (scheme == std::string::npos) return false;
  const std::string o = origin.substr(scheme + 3);
  return o.size() == host.size() &&
         std::equal(o.begin(), o.end(), host.begin(), [](char a, char b) {
           return std::tolower(static_cast<unsigned char>(a)) ==
                  std::tolower(static_cast<unsigned char>(b));
         });
}

sockaddr_in PeerAddress(lws* wsi) {
  sockaddr_in a{};
  socklen_t len = sizeof a;
  getpeername(lws_get_socket_fd(wsi), reinterpret_cast<sockaddr*>(&a), &len);
  return a;
}

// The listen address as a numeric IPv4 address ("" for every interface).
std::string NumericHost(const std::string& host) {
  addrinfo hints{}, *res = nullptr;
  hints.ai_family = AF_INET;
  hints.ai_socktype = SOCK_STREAM;
  if (int rc = getaddrinfo(host.c_str(), nullptr, &hints, &res); rc != 0)
    throw Error("serve: cannot listen on " + host + ": " + gai_strerror(rc));
  char ip[INET_ADDRSTRLEN] = "";
  inet_ntop(AF_INET, &reinterpret_cast<sockaddr_in*>(res->ai_addr)->sin_addr, ip, sizeof ip);
  freeaddrinfo(res);
  return std::string(ip) == "0.0.0.0" ? "" : ip;
}

struct Outgoing {
  std::string text;
  WebBridge::Clock::time_point received;
};

struct Connection {
  long id = 0;
  lws* wsi = nullptr;
  sockaddr_in peer{};
  WebReceiver rx;
  WebBridge::Clock::time_point last_rx;
  std::deque<Outgoing> out;
  explicit Connection(const WebOptions& o) : rx(o.max_message, o.max_rate) {}
};

}  // namespace

struct WebBridge::Impl {
  WebOptions o;
  std::string root, host, scheme;
  TlsFiles tls;
  lws_context* ctx = nullptr;
  int port = 0;
  int wake = -1;
  std::thread thread;
  std::atomic<bool> stop{false};
  Clock::time_point t0 = Clock::now();
  lws_protocols protocols[2] = {};
  // Shared with the server thread, under `mutex`.
  mutable std::mutex mutex;
  std::vector<Event> events;
  std::vector<std::pair<long, Outgoing>> pending;
  WebStats stats;
  // The lws thread's own.
  std::map<long, std::unique_ptr<Connection>> connections;
  long next_id = 1, refusals_logged = 0;

  void Push(Event e) {
    std::lock_guard<std::mutex> lock(mutex);
    events.push_back(std::move(e));
    if (events.size() == 1) {
      const std::uint64_t one = 1;
      if (write(wake, &one, sizeof one) < 0) {
        // The counter is already non-zero (EAGAIN): the server is woken anyway.
      }
    }
  }
  void Log(const std::string& s) {
    Event e;
    e.kind = Event::Kind::kLog;
    e.text = "serve: web: " + s;
    Push(std::move(e));
  }
  // A refusal worth a log line: the first kMaxLogged of them.
  void LogRefusal(const std::string& s) {
    if (refusals_logged < kMaxLogged)
      Log(s + (refusals_logged == kMaxLogged - 1 ? " (no more of these)" : ""));
    ++refusals_logged;
  }
  template <class F>
  void Count(F f) {
    std::lock_guard<std::mutex> lock(mutex);
    f(stats);
  }
  int Http(lws* wsi, const std::string& uri);
  int Callback(lws* wsi, lws_callback_reasons reason, void* user, void* in, std::size_t len);
};

int WebBridge::Impl::Http(lws* wsi, const std::string& uri) {
  WebFile f;
  const sockaddr_in peer = PeerAddress(wsi);
  if (!AllowedSource(o.allow, &peer)) {
    f.status = HTTP_STATUS_FORBIDDEN;
    f.why = "outside --allow";
  } else if (lws_hdr_total_length(wsi, WSI_TOKEN_GET_URI) <= 0) {
    f.status = HTTP_STATUS_METHOD_NOT_ALLOWED;
    f.why = "only GET";
  } else {
    f = ResolveWebPath(root, uri);
  }
  Count([&](WebStats& s) {
    ++s.http_requests;
    if (f.status != 200) ++s.http_refused;
  });
  if (f.status != 200) {
    LogRefusal("refused " + Printable(uri, 200) + " from " + AddressText(peer) + " (" +
               std::to_string(f.status) + ": " + f.why + ")");
    lws_return_http_status(wsi, static_cast<unsigned>(f.status), nullptr);
    return lws_http_transaction_completed(wsi) ? -1 : 0;
  }
  unsigned char headers[256], *p = headers;
  const char kNoCache[] = "no-cache";
  if (lws_add_http_header_by_token(wsi, WSI_TOKEN_HTTP_CACHE_CONTROL,
                                   reinterpret_cast<const unsigned char*>(kNoCache),
                                   sizeof kNoCache - 1, &p, headers + sizeof headers))
    return -1;
  const int n =
      lws_serve_http_file(wsi, f.path.c_str(), f.mime, reinterpret_cast<const char*>(headers),
                          static_cast<int>(p - headers));
  return (n < 0 || (n > 0 && lws_http_transaction_completed(wsi))) ? -1 : 0;
}

int WebBridge::Impl::Callback(lws* wsi, lws_callback_reasons reason, void* user, void* in,
                              std::size_t len) {
  Connection** slot = static_cast<Connection**>(user);
  Connection* c = slot ? *slot : nullptr;
  const Clock::time_point now = Clock::now();
  switch (reason) {
    case LWS_CALLBACK_HTTP:
      return Http(wsi, std::string(static_cast<const char*>(in), len));
    case LWS_CALLBACK_HTTP_FILE_COMPLETION:
      return lws_http_transaction_completed(wsi) ? -1 : 0;
    case LWS_CALLBACK_FILTER_PROTOCOL_CONNECTION: {
      if (const sockaddr_in peer = PeerAddress(wsi); !AllowedSource(o.allow, &peer)) {
        Count([](WebStats& s) { ++s.connections_refused; });
        LogRefusal("refused a WebSocket from " + AddressText(peer) + ": outside --allow");
        return 1;
      }
      const std::string uri = Header(wsi, WSI_TOKEN_GET_URI);
      if (uri != "/ws") {
        Count([](WebStats& s) {
          ++s.http_requests;
          ++s.http_refused;
        });
        LogRefusal("refused a WebSocket on " + Printable(uri, 100) + " from " +
                   AddressText(PeerAddress(wsi)) + " (the WebSocket is /ws)");
        return 1;
      }
      if (const std::string origin = Header(wsi, WSI_TOKEN_ORIGIN);
          !o.any_origin && !SameOrigin(origin, Header(wsi, WSI_TOKEN_HOST))) {
        Count([](WebStats& s) { ++s.connections_refused; });
        LogRefusal("refused a WebSocket from " + AddressText(PeerAddress(wsi)) +
                   ": its page is from " + Printable(origin, 100) +
                   ", not this server (--web-any-origin accepts it)");
        return 1;
      }
      if (static_cast<int>(connections.size()) >= o.max_clients) {
        Count([](WebStats& s) { ++s.connections_refused; });
        LogRefusal("refused a WebSocket from " + AddressText(PeerAddress(wsi)) + ": all " +
                   std::to_string(o.max_clients) + " connections are taken (--web-max-clients)");
        return 1;
      }
      return 0;
    }
    case LWS_CALLBACK_ESTABLISHED: {
      auto conn = std::make_unique<Connection>(o);
      conn->id = next_id++;
      conn->wsi = wsi;
      conn->peer = PeerAddress(wsi);
      conn->last_rx = now;
      *slot = conn.get();
      Log("connection " + std::to_string(conn->id) + " from " + AddressText(conn->peer) + " (" +
          std::to_string(connections.size() + 1) + " of " + std::to_string(o.max_clients) + ")");
      connections[conn->id] = std::move(conn);
      Count([&](WebStats& s) {
        ++s.connections;
        s.connections_open = static_cast<long>(connections.size());
      });
      lws_set_timer_usecs(wsi, static_cast<lws_usec_t>(o.idle_timeout_s * 1e6));
      return 0;
    }
    case LWS_CALLBACK_RECEIVE: {
      if (!c) return -1;
      c->last_rx = now;
      const WebReceiver::Result r = c->rx.Receive(
          static_cast<const char*>(in), len, lws_is_final_fragment(wsi) != 0,
          lws_frame_is_binary(wsi) != 0, std::chrono::duration<double>(now - t0).count());
      switch (r) {
        case WebReceiver::Result::kPending:
          return 0;
        case WebReceiver::Result::kText:
        case WebReceiver::Result::kBinary: {
          Count([](WebStats& s) { ++s.messages; });
          Event e;
          e.kind = r == WebReceiver::Result::kText ? Event::Kind::kText : Event::Kind::kBinary;
          e.connection = c->id;
          e.text = c->rx.message();
          e.received = now;
          e.peer = c->peer;
          Push(std::move(e));
          return 0;
        }
        case WebReceiver::Result::kRateLimited:
          Count([](WebStats& s) { ++s.rate_limited; });
          LogRefusal("connection " + std::to_string(c->id) + ": a message over " +
                     std::to_string(static_cast<long>(o.max_rate)) +
                     " a second dropped (--web-max-rate)");
          return 0;
        case WebReceiver::Result::kTooBig: {
          Count([](WebStats& s) { ++s.oversized; });
          Log("connection " + std::to_string(c->id) + " closed: a message over " +
              std::to_string(o.max_message) + " bytes (--web-max-message)");
          static const char kWhy[] = "message too large";
          lws_close_reason(wsi, LWS_CLOSE_STATUS_MESSAGE_TOO_LARGE,
                           reinterpret_cast<unsigned char*>(const_cast<char*>(kWhy)),
                           sizeof kWhy - 1);
          return -1;
        }
      }
      return 0;
    }
    case LWS_CALLBACK_TIMER: {
      if (!c) return -1;
      const double idle = std::chrono::duration<double>(now - c->last_rx).count();
      if (idle < o.idle_timeout_s) {
        lws_set_timer_usecs(wsi, static_cast<lws_usec_t>((o.idle_timeout_s - idle) * 1e6) + 1000);
        return 0;
      }
      Count([](WebStats& s) { ++s.idle_closed; });
      char seconds[32];
      std::snprintf(seconds, sizeof seconds, "%g", o.idle_timeout_s);
      Log("connection " + std::to_string(c->id) + " closed: nothing received for " + seconds +
          " s (--web-idle-timeout)");
      static const char kWhy[] = "idle";
      lws_close_reason(wsi, LWS_CLOSE_STATUS_GOINGAWAY,
                       reinterpret_cast<unsigned char*>(const_cast<char*>(kWhy)), sizeof kWhy - 1);
      return -1;
    }
    case LWS_CALLBACK_SERVER_WRITEABLE: {
      if (!c || c->out.empty()) return 0;
      const Outgoing m = std::move(c->out.front());
      c->out.pop_front();
      std::vector<unsigned char> buf(LWS_PRE + m.text.size());
      std::memcpy(buf.data() + LWS_PRE, m.text.data(), m.text.size());
      if (lws_write(wsi, buf.data() + LWS_PRE, m.text.size(), LWS_WRITE_TEXT) <
          static_cast<int>(m.text.size()))
        return -1;
      const double us =
          std::chrono::duration<double, std::micro>(Clock::now() - m.received).count();
      Count([&](WebStats& s) {
        ++s.bodies_sent;
        if (s.latency_us.size() < 1000000) s.latency_us.push_back(static_cast<float>(us));
      });
      if (!c->out.empty()) lws_callback_on_writable(wsi);
      return 0;
    }
    case LWS_CALLBACK_CLOSED: {
      if (!c) return 0;
      const long id = c->id;
      const long unsent = static_cast<long>(c->out.size());
      Log("connection " + std::to_string(id) + " from " + AddressText(c->peer) + " closed");
      Event e;
      e.kind = Event::Kind::kClosed;
      e.connection = id;
      e.peer = c->peer;
      Push(std::move(e));
      *slot = nullptr;
      connections.erase(id);
      Count([&](WebStats& s) {
        s.bodies_dropped += unsent;
        s.connections_open = static_cast<long>(connections.size());
      });
      return 0;
    }
    case LWS_CALLBACK_EVENT_WAIT_CANCELLED: {
      std::vector<std::pair<long, Outgoing>> bodies;
      {
        std::lock_guard<std::mutex> lock(mutex);
        bodies.swap(pending);
      }
      long dropped = 0;
      for (auto& [id, m] : bodies) {
        const auto it = connections.find(id);
        if (it == connections.end()) {
          ++dropped;
          continue;
        }
        Connection& to = *it->second;
        to.out.push_back(std::move(m));
        if (to.out.size() > kMaxQueuedBodies) {  // the page fell behind: the newest count
          to.out.pop_front();
          ++dropped;
        }
        lws_callback_on_writable(to.wsi);
      }
      if (dropped) Count([&](WebStats& s) { s.bodies_dropped += dropped; });
      return 0;
    }
    default:
      return lws_callback_http_dummy(wsi, reason, user, in, len);
  }
}

namespace {

int Callback(lws* wsi, lws_callback_reasons reason, void* user, void* in, std::size_t len) {
  auto* impl = static_cast<WebBridge::Impl*>(lws_context_user(lws_get_context(wsi)));
  return impl ? impl->Callback(wsi, reason, user, in, len) : 0;
}

}  // namespace

WebBridge::WebBridge(const std::string& host, const WebOptions& options)
    : impl_(std::make_unique<Impl>()) {
  Impl& m = *impl_;
  m.o = options;
  if (m.o.max_clients < 1) throw Error("serve: --web-max-clients must be at least 1");
  if (m.o.max_message < 64) throw Error("serve: --web-max-message must be at least 64 bytes");
  if (!(m.o.max_rate >= 1)) throw Error("serve: --web-max-rate must be at least 1 a second");
  if (!(m.o.idle_timeout_s > 0)) throw Error("serve: --web-idle-timeout must be positive");
  m.root = CanonicalWebRoot(m.o.root);
  m.host = host;
  m.scheme = m.o.plain ? "http" : "https";
  if (!m.o.plain) {
    if (m.o.cert.empty() != m.o.key.empty()) throw Error("serve: --cert and --key go together");
    m.tls = m.o.cert.empty()
                ? SelfSignedCert(m.o.cert_dir.empty() ? DefaultCertDir() : m.o.cert_dir)
                : GivenCert(m.o.cert, m.o.key);
  }
  const std::string numeric = NumericHost(host);
  m.wake = eventfd(0, EFD_NONBLOCK | EFD_CLOEXEC);
  if (m.wake < 0) throw Error(std::string("serve: eventfd: ") + std::strerror(errno));

  m.protocols[0].name = "avatarposer";
  m.protocols[0].callback = &serve::Callback;
  m.protocols[0].per_session_data_size = sizeof(Connection*);
  m.protocols[0].rx_buffer_size = 4096;
  lws_context_creation_info info{};
  info.port = m.o.port;
  info.iface = numeric.empty() ? nullptr : numeric.c_str();
  info.protocols = m.protocols;
  info.user = &m;
  info.vhost_name = "avatarposer";
  info.alpn = "http/1.1";  // no HTTP/2: the page's WebSocket is a plain HTTP/1.1 upgrade
  info.options = LWS_SERVER_OPTION_DISABLE_IPV6;
  info.fd_limit_per_thread = static_cast<unsigned>(64 + 2 * m.o.max_clients);
  if (!m.o.plain) {
    info.options |= LWS_SERVER_OPTION_DO_SSL_GLOBAL_INIT;
    info.ssl_cert_filepath = m.tls.cert.c_str();
    info.ssl_private_key_filepath = m.tls.key.c_str();
  }
  std::string errors;
  {
    std::lock_guard<std::mutex> lock(g_lws_log_mutex);
    g_lws_log = &errors;
  }
  lws_set_log_level(LLL_ERR, LwsLog);
  m.ctx = lws_create_context(&info);
  {
    std::lock_guard<std::mutex> lock(g_lws_log_mutex);
    g_lws_log = nullptr;
  }
  if (!m.ctx) {
    close(m.wake);
    throw Error("serve: cannot serve the web page on tcp " + host + ":" + std::to_string(m.o.port) +
                ": " + (errors.empty() ? std::string("libwebsockets failed to start") : errors));
  }
  m.port = lws_get_vhost_listen_port(lws_get_vhost_by_name(m.ctx, "avatarposer"));
  m.thread = std::thread([&m] {
    while (!m.stop.load())
      if (lws_service(m.ctx, 0) < 0) break;
  });
}

WebBridge::~WebBridge() {
  Impl& m = *impl_;
  m.stop.store(true);
  lws_cancel_service(m.ctx);
  m.thread.join();
  lws_context_destroy(m.ctx);
  close(m.wake);
}

int WebBridge::port() const { return impl_->port; }
const std::string& WebBridge::fingerprint() const { return impl_->tls.fingerprint; }
int WebBridge::wake_fd() const { return impl_->wake; }

std::vector<std::string> PageAddresses(const std::string& scheme, const std::string& host,
                                       int port) {
  const std::string tail = ":" + std::to_string(port) + "/";
  if (host != "0.0.0.0") return {scheme + "://" + host + tail};
  std::vector<std::string> out;
  ifaddrs* list = nullptr;
  if (getifaddrs(&list) != 0) return {scheme + "://" + host + tail};
  for (const ifaddrs* i = list; i; i = i->ifa_next) {
    if (!i->ifa_addr || i->ifa_addr->sa_family != AF_INET || !(i->ifa_flags & IFF_UP)) continue;
    char text[INET_ADDRSTRLEN];
    const auto* a = reinterpret_cast<const sockaddr_in*>(i->ifa_addr);
    if (inet_ntop(AF_INET, &a->sin_addr, text, sizeof text))
      out.push_back(scheme + "://" + text + tail);
  }
  freeifaddrs(list);
  if (out.empty()) out.push_back(scheme + "://" + host + tail);
  return out;
}

std::string WebBridge::Description() const {
  const Impl& m = *impl_;
  const std::string at = m.host + ":" + std::to_string(m.port);
  std::string s = "web page " + m.scheme + "://" + at + "/ (from " + m.root + "), WebSocket " +
                  (m.o.plain ? "ws" : "wss") + "://" + at + "/ws";
  if (m.host == "0.0.0.0") {
    s += " (every interface: open";
    for (const std::string& url : PageAddresses(m.scheme, m.host, m.port)) s += " " + url;
    s += ")";
  }
  if (m.o.plain) return s + " (plain HTTP: a secure context only as http://localhost)";
  return s + "; certificate " + m.tls.cert + (m.tls.made ? " (made now: " + m.tls.note + ")" : "") +
         ", SHA-256 fingerprint " + m.tls.fingerprint;
}

void WebBridge::Take(std::vector<Event>* events) {
  std::lock_guard<std::mutex> lock(impl_->mutex);
  std::uint64_t n;
  if (read(impl_->wake, &n, sizeof n) < 0) {
    // Nothing was signalled (EAGAIN): there may still be events, taken below.
  }
  events->clear();
  events->swap(impl_->events);
}

void WebBridge::SendBody(long connection, std::string message, Clock::time_point received) {
  {
    std::lock_guard<std::mutex> lock(impl_->mutex);
    impl_->pending.emplace_back(connection, Outgoing{std::move(message), received});
  }
  lws_cancel_service(impl_->ctx);
}

WebStats WebBridge::stats() const {
  std::lock_guard<std::mutex> lock(impl_->mutex);
  return impl_->stats;
}

}  // namespace ap::serve
