// serve's loop (see server.h).
#include "serve/server.h"

#include <arpa/inet.h>
#include <fcntl.h>
#include <lo/lo.h>
#include <netdb.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <map>
#include <numeric>

#include "core/error.h"
#include "serve/input.h"
#include "serve/osc_out.h"

namespace ap::serve {

namespace {

double Mean(const std::vector<float>& v) {
  if (v.empty()) return 0;
  return std::accumulate(v.begin(), v.end(), 0.0) / static_cast<double>(v.size());
}

double Max(const std::vector<float>& v) {
  return v.empty() ? 0 : *std::max_element(v.begin(), v.end());
}

double Percentile(std::vector<float> v, double p) {
  if (v.empty()) return 0;
  const std::size_t k = std::min(
      v.size() - 1,
      static_cast<std::size_t>(std::lround(p / 100.0 * static_cast<double>(v.size() - 1))));
  std::nth_element(v.begin(), v.begin() + static_cast<long>(k), v.end());
  return v[k];
}

}  // namespace

double ServeStats::LatencyMean() const { return Mean(latency_us); }
double ServeStats::LatencyMax() const { return Max(latency_us); }
double ServeStats::LatencyPercentile(double p) const { return Percentile(latency_us, p); }

namespace {

// liblo reports server errors through a C callback; the server being built or run sets this.
thread_local std::string* g_lo_error = nullptr;
void LoError(int num, const char* msg, const char* where) {
  if (g_lo_error)
    *g_lo_error = std::string(msg ? msg : "error") + " (" + std::to_string(num) +
                  (where ? std::string(", ") + where : std::string()) + ")";
}

std::string Fixed(double v, int digits) {
  char b[64];
  std::snprintf(b, sizeof b, "%.*f", digits, v);
  return b;
}

// A non-blocking UDP socket bound to host:port (0: any free port); *bound_port gets the port.
int BindUdp(const std::string& host, int port, const std::string& what, int* bound_port) {
  addrinfo hints{}, *res = nullptr;
  hints.ai_family = AF_INET;
  hints.ai_socktype = SOCK_DGRAM;
  hints.ai_flags = AI_PASSIVE | AI_NUMERICSERV;
  const std::string service = std::to_string(port);
  if (int rc = getaddrinfo(host.c_str(), service.c_str(), &hints, &res); rc != 0)
    throw Error("serve: cannot listen on " + host + ": " + gai_strerror(rc));
  const int fd = socket(res->ai_family, res->ai_socktype | SOCK_NONBLOCK | SOCK_CLOEXEC, 0);
  if (fd < 0) {
    freeaddrinfo(res);
    throw Error(std::string("serve: socket: ") + std::strerror(errno));
  }
  if (bind(fd, res->ai_addr, res->ai_addrlen) != 0) {
    const int e = errno;
    freeaddrinfo(res);
    close(fd);
    throw Error("serve: cannot listen for " + what + " on udp " + host + ":" + service + ": " +
                std::strerror(e));
  }
  freeaddrinfo(res);
  sockaddr_in bound{};
  socklen_t len = sizeof bound;
  getsockname(fd, reinterpret_cast<sockaddr*>(&bound), &len);
  *bound_port = ntohs(bound.sin_port);
  return fd;
}

}  // namespace

struct Server::User {
  std::string name;
  bool present = false, queued = false;
  Clock::time_point last_seen;
  sockaddr_in from{};
  bool has_from = false;
  long connection = 0;  // the web bridge's WebSocket its frames came over last (0: none)
  // Bound (AccessOptions::bind_users): only this source may write to it, the UDP address (IP
  // and port) or the WebSocket (owner_connection > 0) that made it.
  bool bound = false;
  sockaddr_in owner{};
  long owner_connection = 0;
  std::unique_ptr<OscSender> vrchat, vmc;  // to its own address, for "sender" targets
};

struct Server::Impl {
  explicit Impl(Coords in) : coords(in) {}
  Coords coords;
  lo_server osc = nullptr;
  // Per source IP and user, while a frame is open.
  std::map<std::pair<std::uint32_t, std::string>, OscFrameAssembler> assemblers;
  std::unique_ptr<Access> access;
  bool has_osc_key = false;  // /avatarposer/key earlier in the packet being dispatched
  std::string osc_key;
  // An output target: a fixed address (every user's bodies go there), or each user's sender.
  struct Target {
    std::unique_ptr<OscSender> fixed;
    bool to_sender = false;
    int port = 0;
  } vrchat, vmc;
  std::string lo_error;
  long bad_logged = 0, send_errors_logged = 0, refused_logged = 0, access_logged = 0;
  std::vector<User> users;  // one per place of the group
  std::map<std::string, int> place_of;
  struct Queued {
    int place;
    TrackerFrame frame;
    Clock::time_point received;
    const char* source;
    long dropped_before;
    bool capturing;
  };
  std::vector<Queued> queue;
  std::vector<int> batch_users;
  std::vector<TrackerFrame> batch_frames;
  const sockaddr_in* from = nullptr;  // the address of the OSC datagram being dispatched
  std::unique_ptr<WebBridge> web;
  std::vector<WebBridge::Event> web_events;
};

namespace {

// liblo's arguments may be only 4-byte aligned inside the datagram, and lo_arg is a union with
// 8-byte members: read them through memcpy, never as a misaligned lo_arg.
float ArgFloat(const lo_arg* a) {
  float v;
  std::memcpy(&v, a, sizeof v);
  return v;
}
double ArgDouble(const lo_arg* a) {
  double v;
  std::memcpy(&v, a, sizeof v);
  return v;
}
std::string ArgString(const lo_arg* a) { return reinterpret_cast<const char*>(a); }

// The handlers take the user first when the type tag starts with two strings (",ss...").
int OnTracker(const char*, const char* types, lo_arg** argv, int, lo_message, void* data) {
  const int o = types[1] == 's' ? 1 : 0;
  const Vec3 p(ArgFloat(argv[o + 1]), ArgFloat(argv[o + 2]), ArgFloat(argv[o + 3]));
  const Quat q(ArgFloat(argv[o + 4]), ArgFloat(argv[o + 5]), ArgFloat(argv[o + 6]),
               ArgFloat(argv[o + 7]));
  static_cast<Server*>(data)->OscTracker(o ? ArgString(argv[0]) : "", ArgString(argv[o]), p, q);
  return 0;
}

int OnLost(const char*, const char*, lo_arg** argv, int argc, lo_message, void* data) {
  static_cast<Server*>(data)->OscLost(argc == 2 ? ArgString(argv[0]) : "",
                                      ArgString(argv[argc - 1]));
  return 0;
}

int OnFrame(const char*, const char* types, lo_arg** argv, int argc, lo_message, void* data) {
  const bool named = argc >= 1 && types[0] == 's';
  const bool has_time = argc == (named ? 2 : 1) && types[argc - 1] == 'd';
  static_cast<Server*>(data)->OscFrame(named ? ArgString(argv[0]) : "", has_time,
                                       has_time ? ArgDouble(argv[argc - 1]) : 0.0);
  return 0;
}

int OnKey(const char*, const char*, lo_arg** argv, int, lo_message, void* data) {
  static_cast<Server*>(data)->OscKey(ArgString(argv[0]));
  return 0;
}

int OnUnknown(const char* path, const char* types, lo_arg**, int, lo_message, void* data) {
  static_cast<Server*>(data)->BadMessage(
      std::string("OSC ") + path + " ," + (types ? types : "") +
      ": not an avatarposer message (/avatarposer/tracker ,[s]sfffffff, /avatarposer/lost "
      ",[s]s, /avatarposer/frame ,[s]d; the leading s: a user; /avatarposer/key ,s)");
  return 0;
}

std::string Label(const std::string& user) { return user.empty() ? "(unnamed)" : "'" + user + "'"; }

std::string AddressText(const sockaddr_in& a) {
  char ip[INET_ADDRSTRLEN] = "?";
  inet_ntop(AF_INET, &a.sin_addr, ip, sizeof ip);
  return std::string(ip) + ":" + std::to_string(ntohs(a.sin_port));
}

std::unique_ptr<EngineGroup> OneUser(std::unique_ptr<PoseEngine> engine) {
  if (!engine) throw Error("serve: no pose engine");
  std::vector<std::unique_ptr<PoseEngine>> v;
  v.push_back(std::move(engine));
  return std::make_unique<EngineGroup>(std::move(v));
}

}  // namespace

Server::Server(std::unique_ptr<PoseEngine> engine, ServeOptions options)
    : Server(OneUser(std::move(engine)), std::move(options)) {}

Server::Server(std::unique_ptr<EngineGroup> users, ServeOptions options)
    : group_(std::move(users)), options_(std::move(options)) {
  if (!group_) throw Error("serve: no pose engines");
  const std::optional<Calibration>& first = group_->engine(0).calibration();
  calibration_ = first ? *first : Calibration{};
  if (options_.tpose_s < 0 || options_.tpose_s > 60)
    throw Error("serve: a T-pose capture lasts (0, 60] seconds");
  if (!(options_.user_timeout_s > 0)) throw Error("serve: the user timeout must be positive");
  impl_ = std::make_unique<Impl>(options_.in);
  impl_->access = std::make_unique<Access>(ResolveAccess(options_.access, options_.listen_host));
  options_.web.allow = impl_->access->options().allow;
  impl_->users.resize(static_cast<std::size_t>(group_->max_users()));
  // The outputs first: a bad address is refused before any socket is opened.
  const auto target = [](const std::string& spec, Impl::Target* t) {
    if (spec.empty()) return;
    std::string host;
    ParseHostPort(spec, &host, &t->port);
    t->to_sender = host == "sender";
    if (!t->to_sender) t->fixed = std::make_unique<OscSender>(host, t->port);
  };
  target(options_.vrchat, &impl_->vrchat);
  target(options_.vmc, &impl_->vmc);
  // JSON lines and OSC: plain UDP sockets on listen_host (127.0.0.1 unless the user names one).
  json_fd_ = BindUdp(options_.listen_host, options_.json_port, "JSON lines", &json_port_);
  if (options_.osc_port >= 0) {
    try {
      osc_fd_ = BindUdp(options_.listen_host, options_.osc_port, "OSC", &osc_port_);
    } catch (...) {
      close(json_fd_);
      throw;
    }
    // liblo decodes and dispatches what osc_fd_ receives (lo_server_dispatch_data). Its own
    // server socket is a Unix one whose path is removed at once: liblo's UDP servers bind every
    // interface, and this one must receive nothing but what serve hands it.
    char dir[] = "/tmp/avatarposer-osc-XXXXXX";
    if (!mkdtemp(dir)) {
      close(json_fd_);
      close(osc_fd_);
      throw Error(std::string("serve: cannot make a temporary folder for liblo: ") +
                  std::strerror(errno));
    }
    const std::string path = std::string(dir) + "/osc";
    g_lo_error = &impl_->lo_error;
    impl_->osc = lo_server_new_with_proto(path.c_str(), LO_UNIX, LoError);
    g_lo_error = nullptr;
    unlink(path.c_str());
    rmdir(dir);
    if (!impl_->osc) {
      close(json_fd_);
      close(osc_fd_);
      throw Error("serve: cannot start liblo's OSC decoder: " + impl_->lo_error);
    }
    void* data = this;
    for (const char* types : {"sfffffff", "ssfffffff"})
      lo_server_add_method(impl_->osc, "/avatarposer/tracker", types, OnTracker, data);
    for (const char* types : {"s", "ss"})
      lo_server_add_method(impl_->osc, "/avatarposer/lost", types, OnLost, data);
    for (const char* types : {"d", "", "sd", "s"})
      lo_server_add_method(impl_->osc, "/avatarposer/frame", types, OnFrame, data);
    lo_server_add_method(impl_->osc, "/avatarposer/key", "s", OnKey, data);
    lo_server_add_method(impl_->osc, nullptr, nullptr, OnUnknown, data);
  }
  if (options_.web.port >= 0) {
    try {
      impl_->web = std::make_unique<WebBridge>(options_.listen_host, options_.web);
    } catch (...) {
      if (impl_->osc) lo_server_free(impl_->osc);
      close(json_fd_);
      if (osc_fd_ >= 0) close(osc_fd_);
      throw;
    }
  }
  start_ = window_start_ = Clock::now();
}

Server::~Server() {
  if (impl_) impl_->web.reset();
  if (impl_ && impl_->osc) lo_server_free(impl_->osc);
  if (json_fd_ >= 0) close(json_fd_);
  if (osc_fd_ >= 0) close(osc_fd_);
}

void Server::Log(const std::string& s) const {
  if (options_.log) {
    options_.log(s);
  } else {
    std::fprintf(stderr, "%s\n", s.c_str());
    std::fflush(stderr);
  }
}

void Server::BadMessage(const std::string& what) {
  ++stats_.bad_messages;
  if (impl_->bad_logged < 10) {
    // What the sender sent may be binary: quoted with control bytes escaped, cut at 300.
    Log("serve: bad input: " + Printable(what, 300) +
        (impl_->bad_logged == 9 ? " (no more of these)" : ""));
    ++impl_->bad_logged;
  }
}

const PoseEngine* Server::engine(const std::string& user) const {
  const auto it = impl_->place_of.find(user);
  return it == impl_->place_of.end() ? nullptr : &group_->engine(it->second);
}

int Server::num_users() const { return static_cast<int>(impl_->place_of.size()); }

int Server::web_port() const { return impl_->web ? impl_->web->port() : -1; }
const WebBridge* Server::web() const { return impl_->web.get(); }

int Server::Place(const std::string& user, Clock::time_point now, const sockaddr_in* from,
                  long connection) {
  // A user who has timed out leaves first (and with it its binding to a source).
  if (const auto it = impl_->place_of.find(user); it != impl_->place_of.end())
    ExpireUser(it->second, now);
  if (const auto it = impl_->place_of.find(user); it != impl_->place_of.end()) {
    User& u = impl_->users[static_cast<std::size_t>(it->second)];
    const bool owner = u.owner_connection > 0
                           ? connection == u.owner_connection
                           : connection == 0 && from &&
                                 from->sin_addr.s_addr == u.owner.sin_addr.s_addr &&
                                 from->sin_port == u.owner.sin_port;
    if (u.bound && !owner) {
      ++stats_.refused_owner;
      if (impl_->access_logged++ < 10)
        Log("serve: a frame for user " + Label(user) + " from " +
            (connection > 0 ? "WebSocket connection " + std::to_string(connection)
             : from         ? AddressText(*from)
                            : std::string("an unknown source")) +
            " dropped: the user belongs to " +
            (u.owner_connection > 0 ? "WebSocket connection " + std::to_string(u.owner_connection)
                                    : AddressText(u.owner)));
      return -1;
    }
    u.last_seen = now;
    u.connection = connection;
    const bool moved = from && (!u.has_from || u.from.sin_addr.s_addr != from->sin_addr.s_addr);
    if (from) u.from = *from;
    u.has_from = u.has_from || from;
    if (moved) {  // "sender" outputs follow the user's address
      const std::string ip = AddressText(u.from).substr(0, AddressText(u.from).rfind(':'));
      if (impl_->vrchat.to_sender) u.vrchat = std::make_unique<OscSender>(ip, impl_->vrchat.port);
      if (impl_->vmc.to_sender) u.vmc = std::make_unique<OscSender>(ip, impl_->vmc.port);
    }
    return it->second;
  }
  ExpireUsers(now);
  int held = 0;  // users the source holds now
  for (const User& u : impl_->users)
    held += from && u.present && u.has_from && u.from.sin_addr.s_addr == from->sin_addr.s_addr;
  if (!impl_->access->Join(from, held, now)) {
    ++stats_.refused_joins;
    if (impl_->access_logged++ < 10)
      Log("serve: user " + Label(user) + " refused: its source " + AddressText(*from) + " holds " +
          std::to_string(held) + " users or made new ones too fast (--per-source-users, " +
          "--per-source-joins)");
    return -1;
  }
  int place = -1;
  for (std::size_t p = 0; p < impl_->users.size() && place < 0; ++p)
    if (!impl_->users[p].present) place = static_cast<int>(p);
  if (place < 0) {
    ++stats_.frames_refused;
    if (impl_->refused_logged++ < 5)
      Log("serve: user " + Label(user) + " refused: all " + std::to_string(group_->max_users()) +
          " places are taken (--max-users)");
    return -1;
  }
  User& u = impl_->users[static_cast<std::size_t>(place)];
  u = User{};
  u.name = user;
  u.present = true;
  u.last_seen = now;
  u.bound = impl_->access->options().bind_users > 0 && (from || connection > 0);
  if (from) u.owner = *from;
  u.owner_connection = connection;
  impl_->place_of[user] = place;
  PoseEngine& e = group_->engine(place);
  e.SetCalibration(calibration_);  // a new stream, at the size of the flags or the file
  if (options_.tpose_s > 0) e.BeginTPoseCapture(options_.tpose_s);
  ++stats_.users_joined;
  Log("serve: user " + Label(user) + " joined" + (from ? " from " + AddressText(*from) : "") +
      " (" + std::to_string(num_users()) + " of " + std::to_string(group_->max_users()) + ")" +
      (options_.tpose_s > 0 ? "; T-pose capture for " + Fixed(options_.tpose_s, 1) +
                                  " s: stand upright, arms straight out to the sides, palms down"
                            : ""));
  Place(user, now, from, connection);  // address and outputs
  return place;
}

void Server::Leave(int place, const char* why) {
  User& u = impl_->users[static_cast<std::size_t>(place)];
  Log("serve: user " + Label(u.name) + " left (" + why + ")");
  impl_->place_of.erase(u.name);
  for (auto it = impl_->assemblers.begin(); it != impl_->assemblers.end();)
    it = it->first.second == u.name ? impl_->assemblers.erase(it) : std::next(it);
  group_->Reset(place);
  u = User{};
  ++stats_.users_left;
}

void Server::ExpireUser(int place, Clock::time_point now) {
  const User& u = impl_->users[static_cast<std::size_t>(place)];
  if (u.present && !u.queued &&
      now - u.last_seen > std::chrono::duration<double>(options_.user_timeout_s))
    Leave(place, ("no frames for " + Fixed(options_.user_timeout_s, 0) + " s").c_str());
}

void Server::ExpireUsers(Clock::time_point now) {
  for (std::size_t p = 0; p < impl_->users.size(); ++p) ExpireUser(static_cast<int>(p), now);
}

bool Server::HandleFrame(TrackerFrame devices, bool has_time, Clock::time_point received,
                         const char* source, const std::string& user, const sockaddr_in* from,
                         long connection) {
  Flush();
  Queue(user, devices, has_time, received, source, from, connection, nullptr);
  return Flush() > 0;
}

void Server::Queue(const std::string& user, TrackerFrame devices, bool has_time,
                   Clock::time_point received, const char* source, const sockaddr_in* from,
                   long connection, const std::string* key) {
  if (const Access::Verdict v =
          impl_->access->Frame(from, key != nullptr, key ? *key : "", received);
      v != Access::Verdict::kOk)
    return Refuse(v, from, std::string("a ") + source + " frame");
  if (!has_time) devices.time = std::chrono::duration<double>(received - start_).count();
  ++frames_in_;
  ++window_frames_;
  if (std::strcmp(source, "osc") == 0) {
    ++stats_.osc_frames;
  } else if (connection > 0) {
    ++stats_.web_frames;
  } else {
    ++stats_.json_frames;
  }
  const int place = Place(user, received, from, connection);
  if (place < 0) return;
  if (impl_->users[static_cast<std::size_t>(place)].queued) Flush();  // one frame per user
  impl_->users[static_cast<std::size_t>(place)].queued = true;
  const EngineStats& st = group_->engine(place).stats();
  impl_->queue.push_back(
      {place, devices, received, source, st.dropped_backwards + st.dropped_bad_time,
       group_->engine(place).tpose().state == PoseEngine::TPoseState::kCapturing});
}

int Server::Flush() {
  auto& q = impl_->queue;
  if (q.empty()) return 0;
  impl_->batch_users.clear();
  impl_->batch_frames.clear();
  for (const Impl::Queued& f : q) {
    impl_->batch_users.push_back(f.place);
    impl_->batch_frames.push_back(f.frame);
  }
  group_->Push(impl_->batch_users.data(), impl_->batch_frames.data(), static_cast<int>(q.size()));
  int sent = 0;
  for (const Impl::Queued& f : q) {
    User& u = impl_->users[static_cast<std::size_t>(f.place)];
    u.queued = false;
    const PoseEngine& e = group_->engine(f.place);
    if (e.stats().dropped_backwards + e.stats().dropped_bad_time > f.dropped_before)
      ++stats_.engine_dropped;
    const PoseEngine::TPoseState state = e.tpose().state;
    if (f.capturing && state == PoseEngine::TPoseState::kDone)
      Log("serve: user " + Label(u.name) + ": " + e.tpose().message);
    if (f.capturing && state == PoseEngine::TPoseState::kFailed)
      Log("serve: user " + Label(u.name) +
          ": T-pose calibration failed, keeping the previous size: " + e.tpose().message);
    if (e.produced().empty()) continue;
    Send(f.place, e.produced().back(), f.received, f.source);
    ++sent;
  }
  q.clear();
  return sent;
}

void Server::Send(int place, const BodyPose& body, Clock::time_point received, const char* source) {
  User& u = impl_->users[static_cast<std::size_t>(place)];
  OscSender* vrchat = impl_->vrchat.fixed ? impl_->vrchat.fixed.get() : u.vrchat.get();
  OscSender* vmc = impl_->vmc.fixed ? impl_->vmc.fixed.get() : u.vmc.get();
  // The page's body first: queueing it is quick, and the bridge's thread writes it while the
  // OSC messages go out.
  if (impl_->web && u.connection > 0)
    impl_->web->SendBody(u.connection, BodyMessage(u.name, body, options_.in), received);
  if (vrchat)
    stats_.vrchat_messages +=
        vrchat->Send(VrchatMessages(body, options_.out, options_.vrchat_head), false);
  if (vmc) stats_.vmc_messages += vmc->Send(VmcMessages(body, options_.out, body.time), true);
  const double us = std::chrono::duration<double, std::micro>(Clock::now() - received).count();
  for (OscSender* s : {vrchat, vmc}) {
    if (!s || s->errors() == 0) continue;
    stats_.send_errors += s->errors();
    if (impl_->send_errors_logged++ < 5) Log("serve: send failed: " + s->last_error());
    s->ClearErrors();
  }
  ++stats_.poses_sent;
  ++window_poses_;
  if (stats_.latency_us.size() < 1000000) stats_.latency_us.push_back(static_cast<float>(us));
  window_latency_sum_ += us;
  window_latency_max_ = std::max(window_latency_max_, us);
  if (options_.log_frames)
    Log("serve: pose " + std::to_string(stats_.poses_sent) + " (user " + Label(u.name) + ", " +
        source + " frame " + std::to_string(frames_in_) + ", t=" + Fixed(body.time, 3) + " s" +
        (body.tracking ? "" : ", tracking lost") + "): recv->send " + Fixed(us, 1) + " us");
}

void Server::Refuse(Access::Verdict why, const sockaddr_in* from, const std::string& what) {
  const char* reason = "";
  switch (why) {
    case Access::Verdict::kOk:
      return;
    case Access::Verdict::kNotAllowed:
      ++stats_.refused_not_allowed;
      reason = "its source is outside --allow";
      break;
    case Access::Verdict::kBadKey:
      ++stats_.refused_key;
      reason = "it carries no shared key or a wrong one";
      break;
    case Access::Verdict::kOverRate:
      ++stats_.refused_rate;
      reason = "its source sends more frames a second than --per-source-rate";
      break;
  }
  if (impl_->access_logged++ < 10)
    Log("serve: " + what + " from " + (from ? AddressText(*from) : std::string("in-process")) +
        " dropped: " + reason + (impl_->access_logged == 10 ? " (no more of these)" : ""));
}

void Server::OscKey(const std::string& key) {
  impl_->has_osc_key = true;
  impl_->osc_key = key;
}

void Server::OscTracker(const std::string& user, const std::string& name, const Vec3& p,
                        const Quat& q) {
  if (!impl_->access->KeyOk(impl_->has_osc_key, impl_->osc_key))
    return Refuse(Access::Verdict::kBadKey, impl_->from, "OSC /avatarposer/tracker");
  if (const std::string bad = user.empty() ? "" : CheckUser(user); !bad.empty())
    return BadMessage("OSC /avatarposer/tracker: " + bad);
  if (const std::string bad = CheckSample(name, p, q); !bad.empty())
    return BadMessage("OSC /avatarposer/tracker: " + bad);
  const auto at = std::make_pair(impl_->from ? impl_->from->sin_addr.s_addr : 0u, user);
  auto it = impl_->assemblers.find(at);
  if (it == impl_->assemblers.end()) {
    // Open frames are bounded in all and per source IP (a source may hold that many users).
    const int per_source = impl_->access->options().users_per_source;
    const auto from_here =
        std::count_if(impl_->assemblers.begin(), impl_->assemblers.end(),
                      [&](const auto& open) { return open.first.first == at.first; });
    if (impl_->assemblers.size() >= 2 * impl_->users.size() + 1 ||
        (per_source > 0 && from_here > per_source))
      return BadMessage("OSC /avatarposer/tracker: too many users' frames open at once");
    it = impl_->assemblers.emplace(at, OscFrameAssembler(impl_->coords)).first;
  }
  if (!it->second.Tracker(name, p, q))
    BadMessage("OSC /avatarposer/tracker: unknown tracker '" + name +
               "' (head, left, right or pelvis)");
}

void Server::OscLost(const std::string& user, const std::string& name) {
  if (!impl_->access->KeyOk(impl_->has_osc_key, impl_->osc_key))
    return Refuse(Access::Verdict::kBadKey, impl_->from, "OSC /avatarposer/lost");
  if (TrackerIndex(name) < 0)
    return BadMessage("OSC /avatarposer/lost: unknown tracker '" + name + "'");
  if (const auto it = impl_->assemblers.find(
          std::make_pair(impl_->from ? impl_->from->sin_addr.s_addr : 0u, user));
      it != impl_->assemblers.end())
    it->second.Lost(name);  // a frame not yet open has every tracker lost already
}

void Server::OscFrame(const std::string& user, bool has_time, double t) {
  const auto received = Clock::now();
  const auto it =
      impl_->assemblers.find(std::make_pair(impl_->from ? impl_->from->sin_addr.s_addr : 0u, user));
  TrackerFrame f = it != impl_->assemblers.end() ? it->second.Close(t)
                                                 : OscFrameAssembler(impl_->coords).Close(t);
  if (it != impl_->assemblers.end()) impl_->assemblers.erase(it);
  if (const std::string bad = user.empty() ? "" : CheckUser(user); !bad.empty())
    return BadMessage("OSC /avatarposer/frame: " + bad);
  if (const std::string bad = has_time ? CheckTime(t) : ""; !bad.empty())
    return BadMessage("OSC /avatarposer/frame: " + bad);
  Queue(user, f, has_time, received, "osc", impl_->from, 0,
        impl_->has_osc_key ? &impl_->osc_key : nullptr);
}

// The socket readers queue what every waiting datagram holds; Run flushes it as one batch.
void Server::ReadOsc() {
  char buf[65536];
  for (;;) {
    if (options_.max_frames > 0 && frames_in_ >= options_.max_frames) return;
    sockaddr_in from{};
    socklen_t len = sizeof from;
    const ssize_t n =
        recvfrom(osc_fd_, buf, sizeof buf, 0, reinterpret_cast<sockaddr*>(&from), &len);
    if (n < 0) {
      if (errno == EINTR) continue;
      if (errno != EAGAIN && errno != EWOULDBLOCK)
        BadMessage(std::string("OSC: recv: ") + std::strerror(errno));
      return;
    }
    QueueOscDatagram(buf, static_cast<std::size_t>(n), &from);
  }
}

void Server::HandleOscDatagram(char* data, std::size_t size, const sockaddr_in* from) {
  QueueOscDatagram(data, size, from);
  Flush();
}

void Server::QueueOscDatagram(char* data, std::size_t size, const sockaddr_in* from) {
  if (!impl_->osc) return BadMessage("OSC: this server has no OSC input");
  if (!impl_->access->Allowed(from))
    return Refuse(Access::Verdict::kNotAllowed, from, "an OSC packet");
  impl_->lo_error.clear();
  impl_->from = from;
  impl_->has_osc_key = false;
  std::string* const outer = g_lo_error;
  g_lo_error = &impl_->lo_error;
  const int used = lo_server_dispatch_data(impl_->osc, data, size);
  g_lo_error = outer;
  impl_->from = nullptr;
  if (used < 0 || !impl_->lo_error.empty())
    BadMessage("OSC: " +
               (impl_->lo_error.empty() ? std::string("not a valid OSC packet") : impl_->lo_error) +
               " (" + std::to_string(size) + " bytes)");
}

void Server::ReadJson() {
  char buf[65536];
  for (;;) {
    sockaddr_in from{};
    socklen_t len = sizeof from;
    const ssize_t n =
        recvfrom(json_fd_, buf, sizeof buf, 0, reinterpret_cast<sockaddr*>(&from), &len);
    if (n < 0) {
      if (errno != EAGAIN && errno != EWOULDBLOCK && errno != EINTR)
        BadMessage(std::string("JSON socket: ") + std::strerror(errno));
      return;
    }
    QueueJsonDatagram(buf, static_cast<std::size_t>(n), Clock::now(), &from, 0);
    if (options_.max_frames > 0 && frames_in_ >= options_.max_frames) return;
  }
}

void Server::HandleJsonDatagram(const char* data, std::size_t size, Clock::time_point received,
                                const sockaddr_in* from, long connection) {
  QueueJsonDatagram(data, size, received, from, connection);
  Flush();
}

void Server::QueueJsonDatagram(const char* data, std::size_t size, Clock::time_point received,
                               const sockaddr_in* from, long connection) {
  if (!impl_->access->Allowed(from))
    return Refuse(Access::Verdict::kNotAllowed, from,
                  connection > 0 ? "a WebSocket message" : "a JSON datagram");
  std::size_t start = 0;
  while (start < size) {
    std::size_t end = start;
    while (end < size && data[end] != '\n') ++end;
    std::string line(data + start, end - start);
    start = end + 1;
    const auto first = line.find_first_not_of(" \t\r");
    if (first == std::string::npos) continue;
    try {
      ParsedFrame f = ParseJsonFrame(line, options_.in);
      Queue(f.user, f.frame, f.has_time, received, connection > 0 ? "websocket" : "json", from,
            connection, f.has_key ? &f.key : nullptr);
    } catch (const Error& e) {
      BadMessage(std::string(connection > 0 ? "WebSocket" : "JSON") + " line: " + e.what());
    }
    if (options_.max_frames > 0 && frames_in_ >= options_.max_frames) return;
  }
}

void Server::ReadWeb() {
  impl_->web->Take(&impl_->web_events);
  for (const WebBridge::Event& e : impl_->web_events) QueueWebEvent(e);
}

void Server::HandleWebEvent(const WebBridge::Event& event) {
  QueueWebEvent(event);
  Flush();
}

void Server::QueueWebEvent(const WebBridge::Event& e) {
  switch (e.kind) {
    case WebBridge::Event::Kind::kLog:
      Log(e.text);
      break;
    case WebBridge::Event::Kind::kBinary:
      BadMessage("WebSocket connection " + std::to_string(e.connection) + ": a binary message (" +
                 std::to_string(e.text.size()) + " bytes); send JSON lines as text");
      break;
    case WebBridge::Event::Kind::kClosed:
      for (std::size_t p = 0; p < impl_->users.size(); ++p)
        if (impl_->users[p].present && impl_->users[p].connection == e.connection)
          Leave(static_cast<int>(p), "its WebSocket closed");
      break;
    case WebBridge::Event::Kind::kText:
      QueueJsonDatagram(e.text.data(), e.text.size(), e.received, &e.peer, e.connection);
      break;
  }
}

void Server::StatusLine(bool final) {
  const auto now = Clock::now();
  const double t = std::chrono::duration<double>(now - start_).count();
  std::string s =
      "serve: " + std::string(final ? "done after " : "") + Fixed(t, 1) + " s: received " +
      std::to_string(frames_in_) + " frames (json " + std::to_string(stats_.json_frames) +
      ", osc " + std::to_string(stats_.osc_frames) +
      (impl_->web ? ", websocket " + std::to_string(stats_.web_frames) : std::string()) +
      ", bad messages " + std::to_string(stats_.bad_messages) + ", dropped for their time " +
      std::to_string(stats_.engine_dropped) + "), sent " + std::to_string(stats_.poses_sent) +
      " poses (" + std::to_string(stats_.vrchat_messages) + " VRChat + " +
      std::to_string(stats_.vmc_messages) + " VMC messages, " + std::to_string(stats_.send_errors) +
      " send errors); users " + std::to_string(num_users()) + " (joined " +
      std::to_string(stats_.users_joined) + ", left " + std::to_string(stats_.users_left) +
      ", frames refused " + std::to_string(stats_.frames_refused) + ")";
  const AccessOptions& a = impl_->access->options();
  const long refused = stats_.refused_not_allowed + stats_.refused_key + stats_.refused_rate +
                       stats_.refused_owner + stats_.refused_joins;
  if (refused > 0 || !a.allow.empty() || !a.key.empty() || a.bind_users > 0)
    s += "; access refused " + std::to_string(stats_.refused_not_allowed) +
         " from outside --allow, " + std::to_string(stats_.refused_key) + " without the key, " +
         std::to_string(stats_.refused_rate) + " over a source's rate, " +
         std::to_string(stats_.refused_owner) + " for another source's user, " +
         std::to_string(stats_.refused_joins) + " new users over a source's limit";
  if (impl_->web) {
    const WebStats& w = stats_.web = impl_->web->stats();
    s += "; web: " + std::to_string(w.http_requests) + " page requests (" +
         std::to_string(w.http_refused) + " refused), " + std::to_string(w.connections) +
         " WebSocket connections (" + std::to_string(w.connections_open) + " open, " +
         std::to_string(w.connections_refused) + " refused), " + std::to_string(w.messages) +
         " messages (" + std::to_string(w.oversized) + " too large, " +
         std::to_string(w.rate_limited) + " over the rate, " + std::to_string(w.idle_closed) +
         " idle closed), " + std::to_string(w.bodies_sent) + " bodies sent (" +
         std::to_string(w.bodies_dropped) + " dropped)";
    if (final && !w.latency_us.empty())
      s += "; WebSocket message -> body written: mean " + Fixed(Mean(w.latency_us), 1) +
           " us, p50 " + Fixed(Percentile(w.latency_us, 50), 1) + " us, p99 " +
           Fixed(Percentile(w.latency_us, 99), 1) + " us, max " + Fixed(Max(w.latency_us), 1) +
           " us";
  }
  if (final) {
    if (stats_.poses_sent > 0)
      s += "; recv->send latency over " + std::to_string(stats_.latency_us.size()) +
           " poses: mean " + Fixed(stats_.LatencyMean(), 1) + " us, p50 " +
           Fixed(stats_.LatencyPercentile(50), 1) + " us, p99 " +
           Fixed(stats_.LatencyPercentile(99), 1) + " us, max " + Fixed(stats_.LatencyMax(), 1) +
           " us";
  } else if (window_poses_ > 0) {
    s += "; last " + Fixed(std::chrono::duration<double>(now - window_start_).count(), 1) +
         " s: " + std::to_string(window_frames_) + " frames in, recv->send mean " +
         Fixed(window_latency_sum_ / static_cast<double>(window_poses_), 1) + " us, max " +
         Fixed(window_latency_max_, 1) + " us";
  }
  Log(s);
  window_frames_ = window_poses_ = 0;
  window_latency_sum_ = window_latency_max_ = 0;
  window_start_ = now;
}

const ServeStats& Server::Run(const std::atomic<bool>* stop) {
  const Calibration& c = calibration_;
  Log("serve: listening for JSON lines on udp " + options_.listen_host + ":" +
      std::to_string(json_port_) +
      (osc_port_ >= 0 ? ", OSC on udp " + options_.listen_host + ":" + std::to_string(osc_port_)
                      : std::string(", no OSC input")) +
      "; input coords " + CoordsName(options_.in) + "; sending VRChat OSC to " +
      (options_.vrchat.empty() ? "nowhere" : options_.vrchat) + ", VMC to " +
      (options_.vmc.empty() ? "nowhere" : options_.vmc) + " (" + CoordsName(options_.out) +
      " coords); " + std::to_string(group_->num_trackers()) + "-tracker model at " +
      Fixed(group_->engine(0).options().model_fps, 0) + " Hz for up to " +
      std::to_string(group_->max_users()) + (group_->max_users() == 1 ? " user" : " users") +
      "; body scale " + Fixed(c.BodyScale(), 3) + ", arm factor " + Fixed(c.ArmFactor(), 3));
  if (impl_->web) Log("serve: " + impl_->web->Description());
  start_ = window_start_ = Clock::now();
  auto next_status = start_ + std::chrono::duration_cast<Clock::duration>(
                                  std::chrono::duration<double>(options_.log_every_s));
  const auto deadline = start_ + std::chrono::duration_cast<Clock::duration>(
                                     std::chrono::duration<double>(options_.duration_s));
  auto next_expiry = start_;
  g_lo_error = &impl_->lo_error;
  for (;;) {
    if (stop && stop->load()) break;
    if (options_.max_frames > 0 && frames_in_ >= options_.max_frames) break;
    auto now = Clock::now();
    if (options_.duration_s > 0 && now >= deadline) break;
    if (options_.log_every_s > 0 && now >= next_status) {
      StatusLine(false);
      next_status += std::chrono::duration_cast<Clock::duration>(
          std::chrono::duration<double>(options_.log_every_s));
    }
    auto wait = std::chrono::milliseconds(50);
    if (options_.duration_s > 0)
      wait = std::min(wait, std::chrono::duration_cast<std::chrono::milliseconds>(deadline - now) +
                                std::chrono::milliseconds(1));
    // JSON, OSC (-1: none, poll skips it), the web bridge's wake-up (-1: none).
    pollfd fds[3] = {{json_fd_, POLLIN, 0},
                     {osc_fd_, POLLIN, 0},
                     {impl_->web ? impl_->web->wake_fd() : -1, POLLIN, 0}};
    const int rc = poll(fds, 3, static_cast<int>(std::max<long>(0, wait.count())));
    if (rc < 0) {
      if (errno == EINTR) continue;
      g_lo_error = nullptr;
      throw Error(std::string("serve: poll: ") + std::strerror(errno));
    }
    if (fds[0].revents & POLLIN) ReadJson();
    if (fds[1].revents & POLLIN) ReadOsc();
    if (fds[2].revents & POLLIN) ReadWeb();
    Flush();  // every user's frame that arrived: one batch
    if (Clock::now() >= next_expiry) {
      ExpireUsers(Clock::now());
      next_expiry = Clock::now() + std::chrono::seconds(1);
    }
  }
  g_lo_error = nullptr;
  StatusLine(true);
  return stats_;
}

}  // namespace ap::serve
