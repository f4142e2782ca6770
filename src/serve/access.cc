// Who may send serve frames (see access.h).
#include "serve/access.h"

#include <arpa/inet.h>
#include <openssl/crypto.h>
#include <openssl/sha.h>

#include <algorithm>
#include <cctype>
#include <fstream>
#include <iterator>

#include "core/error.h"

namespace ap::serve {

namespace {

constexpr std::size_t kMaxSources = 4096;  // sources tracked at once (idle ones are forgotten)
constexpr double kForgetAfterS = 10;

bool IsLoopback(const std::string& host) {
  in_addr a{};
  return host == "localhost" ||
         (inet_pton(AF_INET, host.c_str(), &a) == 1 && (ntohl(a.s_addr) >> 24) == 127);
}

}  // namespace

Cidr Cidr::Parse(const std::string& text) {
  const std::size_t slash = text.find('/');
  const std::string addr = text.substr(0, slash);
  int bits = 32;
  if (slash != std::string::npos) {
    const std::string b = text.substr(slash + 1);
    if (b.empty() || b.size() > 2 ||
        !std::all_of(b.begin(), b.end(),
                     [](char c) { return std::isdigit(static_cast<unsigned char>(c)); }) ||
        std::stoi(b) > 32)
      throw Error("'" + text + "': the prefix length after / must be 0 to 32");
    bits = std::stoi(b);
  }
  in_addr a{};
  if (inet_pton(AF_INET, addr.c_str(), &a) != 1)
    throw Error("'" + text + "' is not an IPv4 address or network (ADDR or ADDR/BITS)");
  Cidr c;
  c.mask = bits == 0 ? 0 : ~std::uint32_t{0} << (32 - bits);
  c.network = ntohl(a.s_addr) & c.mask;
  return c;
}

bool Cidr::Contains(const in_addr& a) const { return (ntohl(a.s_addr) & mask) == network; }

AccessOptions ResolveAccess(AccessOptions o, const std::string& listen_host) {
  const bool shared = !IsLoopback(listen_host);
  if (o.bind_users < 0) o.bind_users = shared ? 1 : 0;
  if (o.users_per_source < 0) o.users_per_source = shared ? AccessOptions::kUsersPerSource : 0;
  if (o.joins_per_s < 0) o.joins_per_s = shared ? AccessOptions::kJoinsPerSecond : 0;
  if (o.frames_per_s < 0) o.frames_per_s = shared ? AccessOptions::kFramesPerSecond : 0;
  return o;
}

bool KeyMatches(const std::string& given, const std::string& key) {
  unsigned char a[SHA256_DIGEST_LENGTH], b[SHA256_DIGEST_LENGTH];
  SHA256(reinterpret_cast<const unsigned char*>(given.data()), given.size(), a);
  SHA256(reinterpret_cast<const unsigned char*>(key.data()), key.size(), b);
  return CRYPTO_memcmp(a, b, sizeof a) == 0;
}

std::string ReadKeyFile(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw Error("cannot read the key file " + path);
  std::string line;
  std::getline(in, line);
  const auto space = [](unsigned char c) { return std::isspace(c) != 0; };
  line.erase(line.begin(), std::find_if_not(line.begin(), line.end(), space));
  line.erase(std::find_if_not(line.rbegin(), line.rend(), space).base(), line.end());
  if (line.empty()) throw Error("the key file " + path + " is empty (its first line is the key)");
  return line;
}

Access::Access(AccessOptions resolved) : o_(std::move(resolved)) {}

bool AllowedSource(const std::vector<Cidr>& allow, const sockaddr_in* from) {
  if (!from || allow.empty()) return true;
  return std::any_of(allow.begin(), allow.end(),
                     [&](const Cidr& c) { return c.Contains(from->sin_addr); });
}

bool Access::KeyOk(bool has_key, const std::string& key) const {
  return o_.key.empty() || (has_key && KeyMatches(key, o_.key));
}

Access::Source* Access::Find(const sockaddr_in& from, Clock::time_point now) {
  auto it = sources_.find(from.sin_addr.s_addr);
  if (it == sources_.end()) {
    if (sources_.size() >= kMaxSources) {
      for (auto s = sources_.begin(); s != sources_.end();)
        s = std::chrono::duration<double>(now - s->second.last).count() > kForgetAfterS
                ? sources_.erase(s)
                : std::next(s);
      if (sources_.size() >= kMaxSources) return nullptr;
    }
    Source fresh;
    fresh.frames = o_.frames_per_s;
    fresh.joins = o_.users_per_source > 0 ? o_.users_per_source : 1;
    fresh.last = now;
    it = sources_.emplace(from.sin_addr.s_addr, fresh).first;
  }
  Source& s = it->second;
  const double dt = std::max(0.0, std::chrono::duration<double>(now - s.last).count());
  s.frames = std::min(o_.frames_per_s, s.frames + dt * o_.frames_per_s);
  s.joins = std::min(o_.users_per_source > 0 ? double(o_.users_per_source) : 1.0,
                     s.joins + dt * o_.joins_per_s);
  s.last = std::max(s.last, now);
  return &s;
}

Access::Verdict Access::Frame(const sockaddr_in* from, bool has_key, const std::string& key,
                              Clock::time_point now) {
  if (!Allowed(from)) return Verdict::kNotAllowed;
  if (!KeyOk(has_key, key)) return Verdict::kBadKey;
  if (!from || o_.frames_per_s <= 0) return Verdict::kOk;
  Source* s = Find(*from, now);
  if (!s || s->frames < 1) return Verdict::kOverRate;
  s->frames -= 1;
  return Verdict::kOk;
}

bool Access::Join(const sockaddr_in* from, int held, Clock::time_point now) {
  if (!from) return true;
  if (o_.users_per_source > 0 && held >= o_.users_per_source) return false;
  if (o_.joins_per_s <= 0) return true;
  Source* s = Find(*from, now);
  if (!s || s->joins < 1) return false;
  s->joins -= 1;
  return true;
}

}  // namespace ap::serve
