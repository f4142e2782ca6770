// Who may send serve frames (docs/serve.md, "On a shared network"): the --allow list of IPv4
// networks, the shared key frames must carry (compared in constant time), and per-source limits
// (users a source address may hold, new users a second, frames a second). One Access object
// answers for the UDP JSON, OSC and WebSocket paths alike; the server binds each user to the
// source that made it. No sockets here: tested and fuzzed alone.
#pragma once

#include <netinet/in.h>

#include <chrono>
#include <cstdint>
#include <string>
#include <unordered_map>
#include <vector>

namespace ap::serve {

// An IPv4 network, "ADDR" (a /32) or "ADDR/BITS". Parsing throws ap::Error saying what is wrong.
struct Cidr {
  std::uint32_t network = 0, mask = 0;  // host byte order
  static Cidr Parse(const std::string& text);
  bool Contains(const in_addr& a) const;
};

struct AccessOptions {
  std::vector<Cidr> allow;  // empty: every source
  std::string key;          // empty: frames need no key
  // < 0: the default for the listen address (ResolveAccess): off on a loopback address, on for
  // any other. true: a user belongs to the source (IP and port, or WebSocket) that made it.
  int bind_users = -1;
  // Per source IP address; 0: no limit; < 0: the default for the listen address (none on
  // loopback, else kUsersPerSource, kJoinsPerSecond, kFramesPerSecond).
  int users_per_source = -1;  // users it holds at once
  double joins_per_s = -1;    // new users a second (a bucket of users_per_source)
  double frames_per_s = -1;   // frames a second, all protocols together (a 1 s bucket)
  static constexpr int kUsersPerSource = 4;
  static constexpr double kJoinsPerSecond = 1;
  static constexpr double kFramesPerSecond = 600;  // 4 users at 150 Hz
};

// Whether `from` lies in one of the networks (an empty list: every address; nullptr, an
// in-process caller: yes). The web bridge checks its connections with it too.
bool AllowedSource(const std::vector<Cidr>& allow, const sockaddr_in* from);

// The options with each default (< 0) made concrete for a server listening on `listen_host`.
AccessOptions ResolveAccess(AccessOptions o, const std::string& listen_host);

// Whether `given` is `key`, in time that depends on neither (both are hashed, then compared with
// CRYPTO_memcmp).
bool KeyMatches(const std::string& given, const std::string& key);

// The shared key from a file: its first line without surrounding white space; throws ap::Error
// for a missing or empty file.
std::string ReadKeyFile(const std::string& path);

class Access {
 public:
  using Clock = std::chrono::steady_clock;
  enum class Verdict { kOk, kNotAllowed, kBadKey, kOverRate };
  explicit Access(AccessOptions resolved);
  const AccessOptions& options() const { return o_; }
  bool Allowed(const sockaddr_in* from) const { return AllowedSource(o_.allow, from); }
  // Whether a message carries the key (or none is needed).
  bool KeyOk(bool has_key, const std::string& key) const;
  // One frame from `from` (nullptr: an in-process caller, no address checks) carrying `key`
  // (has_key false: none): the allow list, the key, then the source's frame rate.
  Verdict Frame(const sockaddr_in* from, bool has_key, const std::string& key,
                Clock::time_point now);
  // Whether the source may make one more user, holding `held` now (takes a join when it may).
  bool Join(const sockaddr_in* from, int held, Clock::time_point now);

 private:
  struct Source {
    double frames = 0, joins = 0;  // token buckets
    Clock::time_point last;
  };
  Source* Find(const sockaddr_in& from, Clock::time_point now);
  AccessOptions o_;
  std::unordered_map<std::uint32_t, Source> sources_;
};

}  // namespace ap::serve
