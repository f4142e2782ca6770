// `avatarposer serve`'s loop: tracker frames in over UDP (JSON lines on one port, OSC with
// liblo's server on another), through calibration and a PoseEngine, out as VRChat OSC trackers
// and VMC bones (liblo). One thread, poll() on both sockets; bounded by a duration, a frame
// count or a stop flag. Logs received/sent counts and receive->send latency (docs/serve.md).
#pragma once

#include <atomic>
#include <chrono>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "runtime/calibration.h"
#include "runtime/pose_engine.h"
#include "serve/coords.h"

namespace ap::serve {

struct ServeOptions {
  std::string listen_host = "127.0.0.1";  // the JSON and OSC sockets' address
  int json_port = 9100;                   // 0: any free port (see Server::json_port())
  int osc_port = 9101;                    // 0: any free port; -1: no OSC input
  std::string vrchat = "127.0.0.1:9000";  // HOST:PORT, empty: no VRChat output
  std::string vmc = "127.0.0.1:39539";    // HOST:PORT, empty: no VMC output
  bool vrchat_head = true;                // also send /tracking/trackers/head/*
  Coords in = Coords::kOpenXr;
  Coords out = Coords::kUnity;  // VRChat and VMC receivers expect Unity's convention
  // > 0: the first this many seconds of input (by frame time) are a T-pose capture
  // (PoseEngine::BeginTPoseCapture): nothing is sent, then the user's size and device rotations
  // are measured (a failed capture is logged and the calibration kept as it was).
  double tpose_s = 0;
  double duration_s = 0;     // stop after this long (0: no limit)
  long max_frames = 0;       // stop after this many input frames (0: no limit)
  double log_every_s = 5.0;  // a status line this often (0: none)
  bool log_frames = false;   // one line per pose sent, with its receive->send time
  std::function<void(const std::string&)> log;  // default: stderr
};

struct ServeStats {
  long json_frames = 0, osc_frames = 0;  // input frames accepted
  long bad_messages = 0;                 // JSON lines or OSC messages rejected
  long engine_dropped = 0;  // frames the engine dropped (time not increasing, or out of range)
  long poses_sent = 0;      // poses sent (one per input frame that made one)
  long vrchat_messages = 0, vmc_messages = 0, send_errors = 0;
  std::vector<float> latency_us;  // receive -> send, one per pose sent (the first 1e6)
  double LatencyMean() const;
  double LatencyMax() const;
  double LatencyPercentile(double p) const;  // p in [0, 100]
};

class Server {
 public:
  using Clock = std::chrono::steady_clock;
  // Opens the sockets and output addresses; throws ap::Error (a port in use, a bad address).
  // serve's input is device poses: the engine's calibration (EngineOptions::calibration) turns
  // them into the joints'; an engine without one gets Calibration{} (the default devices).
  Server(std::unique_ptr<PoseEngine> engine, ServeOptions options);
  ~Server();
  Server(const Server&) = delete;
  Server& operator=(const Server&) = delete;

  int json_port() const { return json_port_; }
  int osc_port() const { return osc_port_; }
  // Runs until the duration or frame count is reached or *stop turns true.
  const ServeStats& Run(const std::atomic<bool>* stop = nullptr);
  const ServeStats& stats() const { return stats_; }
  PoseEngine& engine() { return *engine_; }
  const Calibration& calibration() const { return *engine_->calibration(); }

  // One input frame (device poses in the project frame), received at `received`; used by the
  // socket handlers and by tests. Returns true when a pose was sent for it.
  bool HandleFrame(TrackerFrame devices, bool has_time, Clock::time_point received,
                   const char* source);
  void BadMessage(const std::string& what);
  // One received datagram: JSON lines (several per datagram) or an OSC packet (a message or a
  // bundle; liblo decodes it in place). What they hold goes through HandleFrame; what is wrong,
  // through BadMessage.
  void HandleJsonDatagram(const char* data, std::size_t size, Clock::time_point received);
  void HandleOscDatagram(char* data, std::size_t size);

 private:
  struct Impl;
  void ReadJson();
  void ReadOsc();
  void StatusLine(bool final);
  void Log(const std::string& s) const;

  std::unique_ptr<PoseEngine> engine_;
  ServeOptions options_;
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
