// `avatarposer serve`'s loop: tracker frames in over UDP (JSON lines on one port, OSC with
// liblo's server on another) and, with --web, over a WebSocket (web_bridge.h), through each
// user's pose engine (calibration, network, IK), out as VRChat OSC trackers and VMC bones
// (liblo) and, to a WebSocket user, as body messages. Several users (named in the input) share
// one EngineGroup: the frames that arrive together run through the network as one batch. One
// thread, poll() on the sockets and the web bridge's wake-up fd; bounded by a duration, a frame
// count or a stop flag. Logs received/sent counts and receive->send latency (docs/serve.md).
#pragma once

#include <atomic>
#include <chrono>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "runtime/calibration.h"
#include "runtime/coords.h"
#include "runtime/engine_group.h"
#include "runtime/pose_engine.h"
#include "serve/access.h"
#include "serve/web_bridge.h"

namespace ap::serve {

struct ServeOptions {
  std::string listen_host = "127.0.0.1";  // the JSON and OSC sockets' address
  int json_port = 9100;                   // 0: any free port (see Server::json_port())
  int osc_port = 9101;                    // 0: any free port; -1: no OSC input
  // HOST:PORT, empty: none. The host "sender" means the address each user's frames come from
  // (each user's body goes back to its own machine); any other host gets every user's bodies.
  std::string vrchat = "127.0.0.1:9000";
  std::string vmc = "127.0.0.1:39539";
  bool vrchat_head = true;  // also send /tracking/trackers/head/*
  Coords in = Coords::kOpenXr;
  Coords out = Coords::kUnity;  // VRChat and VMC receivers expect Unity's convention
  // > 0: the first this many seconds of input (by frame time) are a T-pose capture
  // (PoseEngine::BeginTPoseCapture): nothing is sent, then the user's size and device rotations
  // are measured (a failed capture is logged and the calibration kept as it was).
  double tpose_s = 0;
  // A user who sends nothing for this long leaves (its place is freed; sending again rejoins,
  // with a new stream, and a new T-pose capture with tpose_s).
  double user_timeout_s = 10;
  double duration_s = 0;     // stop after this long (0: no limit)
  long max_frames = 0;       // stop after this many input frames (0: no limit)
  double log_every_s = 5.0;  // a status line this often (0: none)
  bool log_frames = false;   // one line per pose sent, with its receive->send time
  WebOptions web;            // the web bridge (--web): off unless web.port >= 0
  // Who may send frames (--allow, the shared key, binding users to their source, per-source
  // limits); its defaults depend on listen_host (ResolveAccess).
  AccessOptions access;
  std::function<void(const std::string&)> log;  // default: stderr
};

struct ServeStats {
  long json_frames = 0, osc_frames = 0;  // input frames accepted (UDP JSON lines, OSC)
  long web_frames = 0;                   // JSON lines that came over the web bridge
  long bad_messages = 0;                 // JSON lines or OSC messages rejected
  long engine_dropped = 0;  // frames the engine dropped (time not increasing, or out of range)
  long poses_sent = 0;      // poses sent (one per input frame that made one)
  long vrchat_messages = 0, vmc_messages = 0, send_errors = 0;
  long users_joined = 0, users_left = 0;
  long frames_refused = 0;  // frames of users who found every place taken
  // Frames (or, for a source outside --allow, whole datagrams and WebSocket messages) dropped by
  // the access checks (access.h): from outside --allow, without the shared key or with a wrong
  // one, over their source's frame rate, for a user another source holds, and new users over
  // their source's limits.
  long refused_not_allowed = 0, refused_key = 0, refused_rate = 0, refused_owner = 0,
       refused_joins = 0;
  std::vector<float> latency_us;  // receive -> send, one per pose sent (the first 1e6)
  WebStats web;  // the web bridge's counts (updated with each status line and at the end)
  double LatencyMean() const;
  double LatencyMax() const;
  double LatencyPercentile(double p) const;  // p in [0, 100]
};

class Server {
 public:
  using Clock = std::chrono::steady_clock;
  // Opens the sockets and output addresses; throws ap::Error (a port in use, a bad address).
  // Each user has one of the group's engines (group->max_users() users at once). serve's input
  // is device poses: engine 0's calibration (EngineOptions::calibration) is every user's when it
  // joins; an engine without one gets Calibration{} (the default devices).
  Server(std::unique_ptr<EngineGroup> users, ServeOptions options);
  // One user's engine (any model), for tests and single-user tools.
  Server(std::unique_ptr<PoseEngine> engine, ServeOptions options);
  ~Server();
  Server(const Server&) = delete;
  Server& operator=(const Server&) = delete;

  int json_port() const { return json_port_; }
  int osc_port() const { return osc_port_; }
  int web_port() const;  // -1 without the web bridge
  const WebBridge* web() const;
  // Runs until the duration or frame count is reached or *stop turns true.
  const ServeStats& Run(const std::atomic<bool>* stop = nullptr);
  const ServeStats& stats() const { return stats_; }
  // The engine of a user present now (nullptr for one who is not).
  const PoseEngine* engine(const std::string& user = "") const;
  int num_users() const;  // users present now

  // One input frame of `user` (device poses in the project frame), received at `received` from
  // `from` (nullptr: an in-process caller, which the address checks let through; the key is
  // still required); used by tests. Returns true when a
  // pose was sent for it. `connection` (> 0) is the web bridge's WebSocket the frame came over:
  // the user's bodies also go back there (BodyMessage).
  bool HandleFrame(TrackerFrame devices, bool has_time, Clock::time_point received,
                   const char* source, const std::string& user = "",
                   const sockaddr_in* from = nullptr, long connection = 0);
  void BadMessage(const std::string& what);
  // One received datagram: JSON lines (several per datagram) or an OSC packet (a message or a
  // bundle; liblo decodes it in place). The frames they hold are pushed together, as one batch;
  // what is wrong goes through BadMessage. A WebSocket message is a JSON datagram of its
  // `connection`.
  void HandleJsonDatagram(const char* data, std::size_t size, Clock::time_point received,
                          const sockaddr_in* from = nullptr, long connection = 0);
  void HandleOscDatagram(char* data, std::size_t size, const sockaddr_in* from = nullptr);
  // One event of the web bridge: a text message is a JSON datagram of its connection, a binary
  // one a bad message, a log line is logged.
  void HandleWebEvent(const WebBridge::Event& event);

  // The OSC handlers' entry points (liblo calls them while a datagram is dispatched).
  void OscTracker(const std::string& user, const std::string& name, const Vec3& p, const Quat& q);
  void OscLost(const std::string& user, const std::string& name);
  void OscFrame(const std::string& user, bool has_time, double t);
  void OscKey(const std::string& key);  // /avatarposer/key: the key of the rest of the packet

 private:
  struct Impl;
  struct User;
  // Queues a frame for the next Flush (flushing first when the user already has one queued),
  // once the access checks let it through (`key`: the one it carries, nullptr: none).
  void Queue(const std::string& user, TrackerFrame devices, bool has_time,
             Clock::time_point received, const char* source, const sockaddr_in* from,
             long connection, const std::string* key);
  // Counts (and logs, the first few) a frame or datagram the access checks dropped.
  void Refuse(Access::Verdict why, const sockaddr_in* from, const std::string& what);
  // Pushes the queued frames, one batch, and sends the bodies; returns the poses sent.
  int Flush();
  // The user's place, joining when new; -1 (counted) when every place is taken, when the user
  // belongs to another source, or when its source may make no more users.
  int Place(const std::string& user, Clock::time_point now, const sockaddr_in* from,
            long connection);
  void Leave(int place, const char* why);
  void ExpireUser(int place, Clock::time_point now);  // leaves when silent for the timeout
  void ExpireUsers(Clock::time_point now);
  void Send(int place, const BodyPose& body, Clock::time_point received, const char* source);
  void QueueJsonDatagram(const char* data, std::size_t size, Clock::time_point received,
                         const sockaddr_in* from, long connection);
  void QueueOscDatagram(char* data, std::size_t size, const sockaddr_in* from);
  void ReadJson();
  void ReadOsc();
  void ReadWeb();
  void QueueWebEvent(const WebBridge::Event& event);
  void StatusLine(bool final);
  void Log(const std::string& s) const;

  std::unique_ptr<EngineGroup> group_;
  ServeOptions options_;
  Calibration calibration_;  // every user's when it joins
  ServeStats stats_;
  std::unique_ptr<Impl> impl_;
  int json_fd_ = -1, json_port_ = 0, osc_fd_ = -1, osc_port_ = -1;
  Clock::time_point start_;
  long frames_in_ = 0;
  // Status window since the last status line.
  long window_frames_ = 0, window_poses_ = 0;
  double window_latency_sum_ = 0, window_latency_max_ = 0;
  Clock::time_point window_start_;
};

}  // namespace ap::serve
