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
#include <numeric>

#include "core/error.h"
#include "serve/input.h"
#include "serve/osc_out.h"

namespace ap::serve {

double ServeStats::LatencyMean() const {
  if (latency_us.empty()) return 0;
  return std::accumulate(latency_us.begin(), latency_us.end(), 0.0) /
         static_cast<double>(latency_us.size());
}

double ServeStats::LatencyMax() const {
  if (latency_us.empty()) return 0;
  return *std::max_element(latency_us.begin(), latency_us.end());
}

double ServeStats::LatencyPercentile(double p) const {
  if (latency_us.empty()) return 0;
  std::vector<float> v = latency_us;
  const std::size_t k = std::min(
      v.size() - 1,
      static_cast<std::size_t>(std::lround(p / 100.0 * static_cast<double>(v.size() - 1))));
  std::nth_element(v.begin(), v.begin() + static_cast<long>(k), v.end());
  return v[k];
}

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

struct Server::Impl {
  explicit Impl(Coords in) : assembler(in) {}
  lo_server osc = nullptr;
  OscFrameAssembler assembler;
  std::unique_ptr<OscSender> vrchat, vmc;
  std::string lo_error;
  long bad_logged = 0, send_errors_logged = 0;
  std::pair<Server*, OscFrameAssembler*> handler_data;  // the liblo handlers' user data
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

int OnTracker(const char*, const char*, lo_arg** argv, int, lo_message, void* user) {
  auto* s = static_cast<std::pair<Server*, OscFrameAssembler*>*>(user);
  const std::string name = ArgString(argv[0]);
  const Vec3 p(ArgFloat(argv[1]), ArgFloat(argv[2]), ArgFloat(argv[3]));
  const Quat q(ArgFloat(argv[4]), ArgFloat(argv[5]), ArgFloat(argv[6]), ArgFloat(argv[7]));
  if (const std::string bad = CheckSample(name, p, q); !bad.empty()) {
    s->first->BadMessage("OSC /avatarposer/tracker: " + bad);
    return 0;
  }
  if (!s->second->Tracker(name, p, q))
    s->first->BadMessage("OSC /avatarposer/tracker: unknown tracker '" + name +
                         "' (head, left, right or pelvis)");
  return 0;
}

int OnLost(const char*, const char*, lo_arg** argv, int, lo_message, void* user) {
  auto* s = static_cast<std::pair<Server*, OscFrameAssembler*>*>(user);
  const std::string name = ArgString(argv[0]);
  if (!s->second->Lost(name))
    s->first->BadMessage("OSC /avatarposer/lost: unknown tracker '" + name + "'");
  return 0;
}

int OnFrame(const char*, const char* types, lo_arg** argv, int argc, lo_message, void* user) {
  const auto received = Server::Clock::now();
  auto* s = static_cast<std::pair<Server*, OscFrameAssembler*>*>(user);
  const bool has_time = argc == 1 && types[0] == 'd';
  const double t = has_time ? ArgDouble(argv[0]) : 0.0;
  if (const std::string bad = has_time ? CheckTime(t) : ""; !bad.empty()) {
    s->second->Close(0);
    s->first->BadMessage("OSC /avatarposer/frame: " + bad);
    return 0;
  }
  s->first->HandleFrame(s->second->Close(t), has_time, received, "osc");
  return 0;
}

int OnUnknown(const char* path, const char* types, lo_arg**, int, lo_message, void* user) {
  auto* s = static_cast<std::pair<Server*, OscFrameAssembler*>*>(user);
  s->first->BadMessage(std::string("OSC ") + path + " ," + (types ? types : "") +
                       ": not an avatarposer message (/avatarposer/tracker ,sfffffff, "
                       "/avatarposer/lost ,s, /avatarposer/frame ,d)");
  return 0;
}

}  // namespace

Server::Server(std::unique_ptr<PoseEngine> engine, ServeOptions options)
    : engine_(std::move(engine)), options_(std::move(options)) {
  if (!engine_) throw Error("serve: no pose engine");
  if (!engine_->calibration()) engine_->SetCalibration(Calibration{});
  if (options_.tpose_s > 0) engine_->BeginTPoseCapture(options_.tpose_s);
  impl_ = std::make_unique<Impl>(options_.in);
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
    impl_->handler_data = {this, &impl_->assembler};
    void* data = &impl_->handler_data;
    lo_server_add_method(impl_->osc, "/avatarposer/tracker", "sfffffff", OnTracker, data);
    lo_server_add_method(impl_->osc, "/avatarposer/lost", "s", OnLost, data);
    lo_server_add_method(impl_->osc, "/avatarposer/frame", "d", OnFrame, data);
    lo_server_add_method(impl_->osc, "/avatarposer/frame", "", OnFrame, data);
    lo_server_add_method(impl_->osc, nullptr, nullptr, OnUnknown, data);
  }
  std::string host;
  int p = 0;
  if (!options_.vrchat.empty()) {
    ParseHostPort(options_.vrchat, &host, &p);
    impl_->vrchat = std::make_unique<OscSender>(host, p);
  }
  if (!options_.vmc.empty()) {
    ParseHostPort(options_.vmc, &host, &p);
    impl_->vmc = std::make_unique<OscSender>(host, p);
  }
  start_ = window_start_ = Clock::now();
}

Server::~Server() {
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

bool Server::HandleFrame(TrackerFrame devices, bool has_time, Clock::time_point received,
                         const char* source) {
  if (!has_time) devices.time = std::chrono::duration<double>(received - start_).count();
  ++frames_in_;
  ++window_frames_;
  if (std::strcmp(source, "osc") == 0) {
    ++stats_.osc_frames;
  } else {
    ++stats_.json_frames;
  }
  using TPoseState = PoseEngine::TPoseState;
  const bool capturing = engine_->tpose().state == TPoseState::kCapturing;
  if (capturing && engine_->tpose().frames == 0)
    Log("serve: T-pose capture for " + Fixed(options_.tpose_s, 1) +
        " s: stand upright, arms straight out to the sides, palms down");
  const auto dropped = [&] {
    return engine_->stats().dropped_backwards + engine_->stats().dropped_bad_time;
  };
  const long dropped_before = dropped();
  const int produced = engine_->Push(devices);
  if (dropped() > dropped_before) ++stats_.engine_dropped;
  if (capturing && engine_->tpose().state == TPoseState::kDone)
    Log("serve: " + engine_->tpose().message);
  if (capturing && engine_->tpose().state == TPoseState::kFailed)
    Log("serve: T-pose calibration failed, keeping the previous size: " + engine_->tpose().message);
  if (produced == 0) return false;
  const BodyPose& body = engine_->produced().back();
  if (impl_->vrchat)
    stats_.vrchat_messages +=
        impl_->vrchat->Send(VrchatMessages(body, options_.out, options_.vrchat_head), false);
  if (impl_->vmc)
    stats_.vmc_messages += impl_->vmc->Send(VmcMessages(body, options_.out, body.time), true);
  const double us = std::chrono::duration<double, std::micro>(Clock::now() - received).count();
  const long errors =
      (impl_->vrchat ? impl_->vrchat->errors() : 0) + (impl_->vmc ? impl_->vmc->errors() : 0);
  if (errors > stats_.send_errors && impl_->send_errors_logged < 5) {
    const std::string e = impl_->vrchat && impl_->vrchat->errors() ? impl_->vrchat->last_error()
                                                                   : impl_->vmc->last_error();
    Log("serve: send failed: " + e);
    ++impl_->send_errors_logged;
  }
  stats_.send_errors = errors;
  ++stats_.poses_sent;
  ++window_poses_;
  if (stats_.latency_us.size() < 1000000) stats_.latency_us.push_back(static_cast<float>(us));
  window_latency_sum_ += us;
  window_latency_max_ = std::max(window_latency_max_, us);
  if (options_.log_frames)
    Log("serve: pose " + std::to_string(stats_.poses_sent) + " (" + source + " frame " +
        std::to_string(frames_in_) + ", t=" + Fixed(body.time, 3) + " s" +
        (body.tracking ? "" : ", tracking lost") + "): recv->send " + Fixed(us, 1) + " us");
  return true;
}

void Server::ReadOsc() {
  char buf[65536];
  for (;;) {
    if (options_.max_frames > 0 && frames_in_ >= options_.max_frames) return;
    const ssize_t n = recv(osc_fd_, buf, sizeof buf, 0);
    if (n < 0) {
      if (errno == EINTR) continue;
      if (errno != EAGAIN && errno != EWOULDBLOCK)
        BadMessage(std::string("OSC: recv: ") + std::strerror(errno));
      return;
    }
    HandleOscDatagram(buf, static_cast<std::size_t>(n));
  }
}

void Server::HandleOscDatagram(char* data, std::size_t size) {
  if (!impl_->osc) return BadMessage("OSC: this server has no OSC input");
  impl_->lo_error.clear();
  std::string* const outer = g_lo_error;
  g_lo_error = &impl_->lo_error;
  const int used = lo_server_dispatch_data(impl_->osc, data, size);
  g_lo_error = outer;
  if (used < 0 || !impl_->lo_error.empty())
    BadMessage("OSC: " +
               (impl_->lo_error.empty() ? std::string("not a valid OSC packet") : impl_->lo_error) +
               " (" + std::to_string(size) + " bytes)");
}

void Server::ReadJson() {
  char buf[65536];
  for (;;) {
    const ssize_t n = recv(json_fd_, buf, sizeof buf, 0);
    if (n < 0) {
      if (errno != EAGAIN && errno != EWOULDBLOCK && errno != EINTR)
        BadMessage(std::string("JSON socket: ") + std::strerror(errno));
      return;
    }
    HandleJsonDatagram(buf, static_cast<std::size_t>(n), Clock::now());
    if (options_.max_frames > 0 && frames_in_ >= options_.max_frames) return;
  }
}

void Server::HandleJsonDatagram(const char* data, std::size_t size, Clock::time_point received) {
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
      HandleFrame(f.frame, f.has_time, received, "json");
    } catch (const Error& e) {
      BadMessage(std::string("JSON line: ") + e.what());
    }
    if (options_.max_frames > 0 && frames_in_ >= options_.max_frames) return;
  }
}

void Server::StatusLine(bool final) {
  const auto now = Clock::now();
  const double t = std::chrono::duration<double>(now - start_).count();
  std::string s =
      "serve: " + std::string(final ? "done after " : "") + Fixed(t, 1) + " s: received " +
      std::to_string(frames_in_) + " frames (json " + std::to_string(stats_.json_frames) +
      ", osc " + std::to_string(stats_.osc_frames) + ", bad messages " +
      std::to_string(stats_.bad_messages) + ", dropped for their time " +
      std::to_string(stats_.engine_dropped) + "), sent " + std::to_string(stats_.poses_sent) +
      " poses (" + std::to_string(stats_.vrchat_messages) + " VRChat + " +
      std::to_string(stats_.vmc_messages) + " VMC messages, " + std::to_string(stats_.send_errors) +
      " send errors)";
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
  const Calibration& c = calibration();
  Log("serve: listening for JSON lines on udp " + options_.listen_host + ":" +
      std::to_string(json_port_) +
      (osc_port_ >= 0 ? ", OSC on udp " + options_.listen_host + ":" + std::to_string(osc_port_)
                      : std::string(", no OSC input")) +
      "; input coords " + CoordsName(options_.in) + "; sending VRChat OSC to " +
      (options_.vrchat.empty() ? "nowhere" : options_.vrchat) + ", VMC to " +
      (options_.vmc.empty() ? "nowhere" : options_.vmc) + " (" + CoordsName(options_.out) +
      " coords); " + std::to_string(engine_->num_trackers()) + "-tracker model at " +
      Fixed(engine_->options().model_fps, 0) + " Hz; body scale " + Fixed(c.BodyScale(), 3) +
      ", arm factor " + Fixed(c.ArmFactor(), 3));
  start_ = window_start_ = Clock::now();
  auto next_status = start_ + std::chrono::duration_cast<Clock::duration>(
                                  std::chrono::duration<double>(options_.log_every_s));
  const auto deadline = start_ + std::chrono::duration_cast<Clock::duration>(
                                     std::chrono::duration<double>(options_.duration_s));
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
    pollfd fds[2] = {{json_fd_, POLLIN, 0}, {-1, POLLIN, 0}};
    nfds_t nfds = 1;
    if (osc_fd_ >= 0) {
      fds[1].fd = osc_fd_;
      nfds = 2;
    }
    const int rc = poll(fds, nfds, static_cast<int>(std::max<long>(0, wait.count())));
    if (rc < 0) {
      if (errno == EINTR) continue;
      g_lo_error = nullptr;
      throw Error(std::string("serve: poll: ") + std::strerror(errno));
    }
    if (fds[0].revents & POLLIN) ReadJson();
    if (nfds == 2 && (fds[1].revents & POLLIN)) {
      ReadOsc();
    }
  }
  g_lo_error = nullptr;
  StatusLine(true);
  return stats_;
}

}  // namespace ap::serve
