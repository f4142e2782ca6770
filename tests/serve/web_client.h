// Test helper for the web bridge's tests: a tiny client on 127.0.0.1 over TCP, with TLS
// (OpenSSL; any certificate is accepted and the server's SHA-256 fingerprint kept) or plain.
// It sends raw HTTP requests (so a test can send paths no browser would) and WebSocket frames
// (masked, as a client must), and reads responses and frames with a deadline.
#pragma once

#include <arpa/inet.h>
#include <netinet/in.h>
#include <openssl/err.h>
#include <openssl/ssl.h>
#include <openssl/x509.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <chrono>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <string>

namespace ap::serve::test {

class WebClient {
 public:
  using Clock = std::chrono::steady_clock;
  WebClient(int port, bool tls) {
    fd_ = socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
    sockaddr_in to{};
    to.sin_family = AF_INET;
    to.sin_port = htons(static_cast<std::uint16_t>(port));
    to.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    timeval tv{5, 0};  // a bound on every blocking read and write
    setsockopt(fd_, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv);
    setsockopt(fd_, SOL_SOCKET, SO_SNDTIMEO, &tv, sizeof tv);
    if (connect(fd_, reinterpret_cast<sockaddr*>(&to), sizeof to) != 0) return;
    if (tls) {
      ctx_ = SSL_CTX_new(TLS_client_method());
      SSL_CTX_set_verify(ctx_, SSL_VERIFY_NONE, nullptr);
      ssl_ = SSL_new(ctx_);
      SSL_set_fd(ssl_, fd_);
      SSL_set_tlsext_host_name(ssl_, "localhost");
      if (SSL_connect(ssl_) != 1) return;
      if (X509* x = SSL_get1_peer_certificate(ssl_)) {
        unsigned char md[EVP_MAX_MD_SIZE];
        unsigned int n = 0;
        X509_digest(x, EVP_sha256(), md, &n);
        for (unsigned int i = 0; i < n; ++i) {
          char b[4];
          std::snprintf(b, sizeof b, "%s%02X", i ? ":" : "", md[i]);
          fingerprint += b;
        }
        X509_free(x);
      }
    }
    ok_ = true;
  }
  ~WebClient() {
    if (ssl_) {
      SSL_shutdown(ssl_);
      SSL_free(ssl_);
    }
    if (ctx_) SSL_CTX_free(ctx_);
    if (fd_ >= 0) close(fd_);
  }
  WebClient(const WebClient&) = delete;
  WebClient& operator=(const WebClient&) = delete;

  bool ok() const { return ok_; }
  std::string fingerprint;  // the server certificate's SHA-256, "AB:CD:..."

  bool Write(const std::string& bytes) {
    if (!ok_) return false;
    std::size_t done = 0;
    while (done < bytes.size()) {
      const long n =
          ssl_ ? SSL_write(ssl_, bytes.data() + done, static_cast<int>(bytes.size() - done))
               : send(fd_, bytes.data() + done, bytes.size() - done, MSG_NOSIGNAL);
      if (n <= 0) return false;
      done += static_cast<std::size_t>(n);
    }
    return true;
  }

  struct Response {
    int status = 0;
    std::string type, body, head;
  };
  // One request with Connection: close (and no body); the whole response.
  Response Get(const std::string& path, const std::string& method = "GET") {
    Response r;
    if (!Write(method + " " + path +
               " HTTP/1.1\r\nHost: localhost\r\nContent-Length: 0\r\nConnection: close\r\n\r\n"))
      return r;
    while (Fill(Clock::now() + std::chrono::seconds(5))) {
    }
    const std::size_t end = buffer_.find("\r\n\r\n");
    if (end == std::string::npos) return r;
    r.head = buffer_.substr(0, end);
    r.body = buffer_.substr(end + 4);
    std::sscanf(r.head.c_str(), "HTTP/1.%*d %d", &r.status);
    std::string lower = r.head;
    for (char& c : lower) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    const std::size_t t = lower.find("\r\ncontent-type:");
    if (t != std::string::npos) {
      const std::size_t v = r.head.find_first_not_of(' ', t + 15);
      r.type = r.head.substr(v, r.head.find("\r\n", v) - v);
    }
    return r;
  }

  // The WebSocket handshake on `path`; true when the server switched protocols (101).
  // `origin`: the Origin a browser would send ("": none), with Host: localhost.
  bool Upgrade(const std::string& path = "/ws", const std::string& origin = "") {
    if (!Write("GET " + path +
               " HTTP/1.1\r\nHost: localhost\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n" +
               (origin.empty() ? "" : "Origin: " + origin + "\r\n") +
               "Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n\r\n"))
      return false;
    const auto deadline = Clock::now() + std::chrono::seconds(5);
    while (buffer_.find("\r\n\r\n") == std::string::npos)
      if (!Fill(deadline)) return false;
    const std::size_t end = buffer_.find("\r\n\r\n");
    const bool switched = buffer_.compare(0, 12, "HTTP/1.1 101") == 0;
    buffer_.erase(0, end + 4);
    return switched;
  }

  // One frame (opcode 1 text, 2 binary, 0 continuation; `final` false leaves the message open).
  bool SendFrame(const std::string& payload, int opcode = 1, bool final = true) {
    std::string f;
    f += static_cast<char>((final ? 0x80 : 0) | opcode);
    const std::uint64_t n = payload.size();
    if (n < 126) {
      f += static_cast<char>(0x80 | n);
    } else if (n < 65536) {
      f += static_cast<char>(0x80 | 126);
      f += static_cast<char>(n >> 8);
      f += static_cast<char>(n & 0xff);
    } else {
      f += static_cast<char>(0x80 | 127);
      for (int s = 56; s >= 0; s -= 8) f += static_cast<char>((n >> s) & 0xff);
    }
    const unsigned char mask[4] = {0x12, 0x34, 0x56, 0x78};
    f.append(reinterpret_cast<const char*>(mask), 4);
    for (std::size_t i = 0; i < n; ++i) f += static_cast<char>(payload[i] ^ mask[i % 4]);
    return Write(f);
  }

  struct Frame {
    int opcode = -1;  // -1: nothing before the deadline, or the connection closed
    std::string payload;
  };
  Frame ReadFrame(int timeout_ms = 5000) {
    const auto deadline = Clock::now() + std::chrono::milliseconds(timeout_ms);
    for (;;) {
      if (buffer_.size() >= 2) {
        const auto b = [this](std::size_t i) { return static_cast<unsigned char>(buffer_[i]); };
        std::uint64_t n = b(1) & 0x7f;
        std::size_t at = 2;
        if (n == 126 && buffer_.size() >= 4) {
          n = (std::uint64_t{b(2)} << 8) | b(3);
          at = 4;
        } else if (n == 127 && buffer_.size() >= 10) {
          n = 0;
          for (std::size_t i = 2; i < 10; ++i) n = (n << 8) | b(i);
          at = 10;
        }
        if ((b(1) & 0x7f) < 126 || at > 2) {
          if (buffer_.size() >= at + n) {
            Frame f;
            f.opcode = b(0) & 0x0f;
            f.payload = buffer_.substr(at, n);
            buffer_.erase(0, at + n);
            return f;
          }
        }
      }
      if (!Fill(deadline)) return {};
    }
  }
  // The next text frame (skipping others), or opcode -1 / 8 (closed).
  Frame ReadText(int timeout_ms = 5000) {
    for (;;) {
      Frame f = ReadFrame(timeout_ms);
      if (f.opcode == 1 || f.opcode == 8 || f.opcode == -1) return f;
    }
  }

 private:
  // Reads what arrives before the deadline into buffer_; false on EOF, error or timeout.
  bool Fill(Clock::time_point deadline) {
    if (!ok_) return false;
    if (!(ssl_ && SSL_pending(ssl_) > 0)) {
      const auto left =
          std::chrono::duration_cast<std::chrono::milliseconds>(deadline - Clock::now()).count();
      if (left <= 0) return false;
      pollfd p{fd_, POLLIN, 0};
      if (poll(&p, 1, static_cast<int>(left)) <= 0) return false;
    }
    char buf[16384];
    const long n = ssl_ ? SSL_read(ssl_, buf, sizeof buf) : recv(fd_, buf, sizeof buf, 0);
    if (n <= 0) {
      if (ssl_ && SSL_get_error(ssl_, static_cast<int>(n)) == SSL_ERROR_WANT_READ) return true;
      return false;
    }
    buffer_.append(buf, static_cast<std::size_t>(n));
    return true;
  }

  int fd_ = -1;
  SSL_CTX* ctx_ = nullptr;
  SSL* ssl_ = nullptr;
  bool ok_ = false;
  std::string buffer_;
};

}  // namespace ap::serve::test
