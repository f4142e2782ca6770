// The web bridge of `serve --web PORT` (docs/serve.md, "Web bridge"): one HTTPS port (HTTP with
// --web-plain) that serves the WebXR page's files and a WebSocket at /ws. Each WebSocket text
// message is JSON lines of protocol v1, exactly a UDP datagram's content: the server thread
// hands it to the same parser and Server entry points. After each pose of a WebSocket user the
// server sends that connection a body message (BodyMessage). libwebsockets runs the port on a
// thread of its own (see web_bridge.cc for why); messages reach the server thread through a
// queue and an eventfd in its poll() set, bodies go back through a queue and lws_cancel_service.
#pragma once

#include <netinet/in.h>

#include <chrono>
#include <cstddef>
#include <memory>
#include <string>
#include <vector>

#include "runtime/coords.h"
#include "runtime/tracking.h"
#include "serve/access.h"

namespace ap::serve {

struct WebOptions {
  int port = -1;          // -1: no web bridge; 0: any free port (WebBridge::port())
  std::string root;       // the page's folder (index.html, *.js, *.mjs, *.wasm, *.safetensors)
  bool plain = false;     // HTTP and WS instead of HTTPS and WSS
  std::string cert, key;  // the TLS pair (--cert, --key); empty: the self-signed pair
  std::string cert_dir;   // where the self-signed pair is kept (empty: DefaultCertDir())
  int max_clients = 8;    // WebSocket connections at once; more are refused
  std::size_t max_message = 16384;  // bytes; a larger message closes its connection
  double max_rate = 500;            // messages a second per connection (burst: as many); the
                                    // rest are dropped and counted
  double idle_timeout_s = 30;       // a connection that sends nothing this long is closed
  // false: a browser's WebSocket is accepted only from a page of this server (its Origin's host
  // and port are the Host it connects to), so another site open in a browser on the PC cannot
  // send poses; true (--web-any-origin): from any page.
  bool any_origin = false;
  // Page requests and WebSocket connections from outside these networks are refused (403, or
  // the upgrade refused) and counted; empty: from anywhere. Server sets it from --allow.
  std::vector<Cidr> allow;
};

struct WebStats {
  long http_requests = 0, http_refused = 0;  // page requests, and those refused (403/404/405)
  long connections = 0, connections_open = 0;
  long connections_refused = 0;  // over --web-max-clients, from another site's page, or from
                                 // outside --allow (also counted in http_refused for a page)
  long messages = 0;             // WebSocket messages handed to the server
  long oversized = 0, rate_limited = 0, idle_closed = 0;
  long bodies_sent = 0, bodies_dropped = 0;  // dropped: the connection closed or fell behind
  std::vector<float> latency_us;  // message received -> its body written to the socket (1e6)
};

// One connection's receive side: a message's fragments joined, its size bounded and the
// connection's rate limited (a token bucket of max_rate a second). No sockets: fuzzed alone.
class WebReceiver {
 public:
  enum class Result { kPending, kText, kBinary, kRateLimited, kTooBig };
  WebReceiver(std::size_t max_message, double max_rate);
  // One piece of a message (`final`: its last), at time now_s (seconds, increasing). kText or
  // kBinary: message() holds the whole message. kTooBig: close the connection.
  Result Receive(const char* data, std::size_t size, bool final, bool binary, double now_s);
  const std::string& message() const { return message_; }

 private:
  std::size_t max_message_;
  double max_rate_, tokens_, last_s_ = 0;
  bool in_message_ = false;
  std::string message_;
};

// The body message of one pose for the page: {"v":1,"type":"body","user":"...","t":...,
// "tracking":true,"positions":[22 joints x,y,z]}, positions in `coords` (the input's
// convention), metres.
std::string BodyMessage(const std::string& user, const BodyPose& body, Coords coords);

// The page's addresses, SCHEME://HOST:PORT/: one for a host, or for 0.0.0.0 (every interface)
// one per IPv4 address of this machine that is up, loopback included, so that a person knows
// what to type into the headset's browser.
std::vector<std::string> PageAddresses(const std::string& scheme, const std::string& host,
                                       int port);

class WebBridge {
 public:
  using Clock = std::chrono::steady_clock;
  struct Event {
    enum class Kind { kText, kBinary, kLog, kClosed } kind;  // kClosed: `connection` closed
    long connection = 0;  // 1, 2, ...: which WebSocket connection
    std::string text;     // the message, or the log line
    Clock::time_point received;
    sockaddr_in peer{};
  };
  // Binds host:port and starts the port's thread; throws ap::Error (a missing page folder, a
  // port in use, an unusable certificate).
  WebBridge(const std::string& host, const WebOptions& options);
  ~WebBridge();
  WebBridge(const WebBridge&) = delete;
  WebBridge& operator=(const WebBridge&) = delete;

  int port() const;
  // What the startup log says: the URLs, the page's folder, the certificate and its fingerprint.
  std::string Description() const;
  const std::string& fingerprint() const;  // "" with plain HTTP
  int wake_fd() const;                     // readable while events wait
  void Take(std::vector<Event>* events);   // the waiting events, in order (replaces *events)
  // Queues a body message for a connection (dropped, and counted, if it has closed).
  void SendBody(long connection, std::string message, Clock::time_point received);
  WebStats stats() const;

  struct Impl;  // public only for the libwebsockets callback (web_bridge.cc)

 private:
  std::unique_ptr<Impl> impl_;
};

}  // namespace ap::serve
