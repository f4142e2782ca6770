// avatarposer serve: live tracker poses in over UDP (JSON lines, OSC) and, with --web, from the
// WebXR page over a WebSocket; full-body pose out as VRChat OSC trackers and VMC bones, and back
// to the page (docs/serve.md). Built with src/serve.
#ifdef AP_HAVE_SERVE
#include <atomic>
#include <csignal>
#include <cstdio>
#include <filesystem>
#include <string>
#include <vector>

#include "command.h"
#include "core/error.h"
#include "engine_flags.h"
#include "offline/pose_method.h"
#include "runtime/calibration.h"
#include "serve/osc_out.h"
#include "serve/server.h"

namespace {

std::atomic<bool> g_stop{false};

// The page's folder when --web-root names none: installed, <prefix>/share/avatarposer/web beside
// bin/; in the build tree (build/bin/avatarposer), build-web/ beside build/ (make web fills it).
std::string DefaultWebRoot() {
  const std::filesystem::path bin = std::filesystem::path(ap::tool::SelfPath()).parent_path();
  const std::filesystem::path installed = bin / ".." / "share" / "avatarposer" / "web";
  std::error_code ec;
  if (std::filesystem::is_directory(installed, ec)) return installed.lexically_normal().string();
  return (bin / ".." / ".." / "build-web").lexically_normal().string();
}

extern "C" void OnSignal(int) { g_stop.store(true); }

ap::tool::Registration reg(
    "serve", "Stream tracker poses in (UDP JSON lines / OSC), body out (VRChat OSC, VMC)",
    [](CLI::App& app) {
      struct Args {
        std::string listen = "127.0.0.1", vrchat = "127.0.0.1:9000", vmc = "127.0.0.1:39539",
                    coords = "openxr", out_coords = "unity", calibration;
        ap::tool::MethodFlags method;
        ap::tool::EngineFlags engine;
        int port = 9100, osc_port = 9101;
        double duration = 0, log_every = 5, tpose = 0, user_timeout = 10;
        int max_users = 16;
        long max_frames = 0;
        bool log_frames = false, no_vrchat = false, no_vmc = false, no_head = false;
        int web = -1;
        std::string web_root, cert, key;
        bool web_plain = false;
        ap::serve::WebOptions web_limits;
        double stature = 0, arm_span = 0;
        std::vector<std::string> allow;
        std::string shared_key, shared_key_file, bind_users;
        ap::serve::AccessOptions access;
      };
      auto a = std::make_shared<Args>();
      a->method.Add(app);
      app.add_option("--port", a->port, "UDP port for JSON-lines frames")->capture_default_str();
      app.add_option("--osc-port", a->osc_port, "UDP port for OSC frames (-1: none)")
          ->capture_default_str();
      app.add_option("--listen", a->listen,
                     "address the JSON and OSC ports bind (0.0.0.0: every one)")
          ->capture_default_str();
      app.add_option("--vrchat", a->vrchat,
                     "VRChat OSC receiver HOST:PORT (sender:PORT: each user's own address)")
          ->capture_default_str();
      app.add_option("--vmc", a->vmc,
                     "VMC protocol receiver HOST:PORT (sender:PORT: each user's own address)")
          ->capture_default_str();
      app.add_flag("--no-vrchat", a->no_vrchat, "send no VRChat OSC");
      app.add_flag("--no-vmc", a->no_vmc, "send no VMC");
      app.add_flag("--no-vrchat-head", a->no_head, "leave out /tracking/trackers/head/*");
      app.add_option("--coords", a->coords, "input convention: openxr, unity or smpl")
          ->capture_default_str();
      app.add_option("--out-coords", a->out_coords,
                     "output convention (VRChat and VMC expect unity)")
          ->capture_default_str();
      app.add_option("--calibration", a->calibration,
                     "calibration JSON (configs/calibration.json)");
      app.add_option("--height", a->stature, "user's standing height in m (overrides the file)")
          ->check(ap::tool::FiniteRange(0.5, 2.8));
      app.add_option("--arm-span", a->arm_span, "user's fingertip arm span in m")
          ->check(ap::tool::FiniteRange(0.5, 3.0));
      app.add_option("--tpose", a->tpose,
                     "treat the first S seconds of input as a T-pose capture (measures the "
                     "size and how the devices are held)")
          ->check(ap::tool::FiniteRange(0, 60));
      app.add_option("--max-users", a->max_users,
                     "users served at once (frames name theirs: \"user\" in JSON, a leading "
                     "string in OSC); their network steps run as one batch")
          ->capture_default_str()
          ->check(CLI::Range(1, 4096));
      app.add_option("--user-timeout", a->user_timeout,
                     "a user who sends nothing for S seconds leaves, freeing its place")
          ->capture_default_str()
          ->check(ap::tool::FiniteRange(0.1, 86400));
      app.add_option("--allow", a->allow,
                     "accept frames, the page and WebSockets only from this IPv4 address or "
                     "network ADDR[/BITS] (repeatable; default: from anywhere)");
      app.add_option("--shared-key-file", a->shared_key_file,
                     "frames must carry the key on this file's first line (JSON \"key\", OSC "
                     "/avatarposer/key); a file keeps it out of ps");
      app.add_option("--shared-key", a->shared_key,
                     "the shared key itself (visible in ps: for tests; prefer --shared-key-file)");
      app.add_option("--bind-users", a->bind_users,
                     "on: a user belongs to the source (UDP address and port, or WebSocket) that "
                     "made it until it times out (default: on unless --listen is loopback)")
          ->check(CLI::IsMember({"on", "off"}));
      app.add_option("--per-source-users", a->access.users_per_source,
                     "users one source IP may hold at once (0: no limit; default: 4 unless "
                     "--listen is loopback)")
          ->check(CLI::Range(0, 4096));
      app.add_option("--per-source-joins", a->access.joins_per_s,
                     "new users a second one source IP may make (0: no limit; default: 1 unless "
                     "--listen is loopback)")
          ->check(ap::tool::FiniteRange(0, 1e6));
      app.add_option("--per-source-rate", a->access.frames_per_s,
                     "frames a second one source IP may send, all inputs together (0: no limit; "
                     "default: 600 unless --listen is loopback)")
          ->check(ap::tool::FiniteRange(0, 1e7));
      app.add_option("--web", a->web,
                     "serve the WebXR page (HTTPS) and its WebSocket (/ws) on this TCP port of "
                     "--listen's address")
          ->check(CLI::Range(0, 65535));
      app.add_option("--web-root", a->web_root,
                     "the page's folder (default: share/avatarposer/web when installed, else "
                     "build-web/ of the build tree)");
      app.add_flag("--web-plain,--no-tls", a->web_plain,
                   "plain HTTP and WS (a secure context only as http://localhost, e.g. with adb "
                   "reverse)");
      app.add_option("--cert", a->cert,
                     "TLS certificate (PEM) for --web (default: a self-signed one, made once)");
      app.add_option("--key", a->key, "its private key (PEM)");
      app.add_flag("--web-any-origin", a->web_limits.any_origin,
                   "accept the WebSocket from pages of other sites too (default: only from the "
                   "page this port serves)");
      app.add_option("--web-max-clients", a->web_limits.max_clients,
                     "WebSocket connections at once")
          ->capture_default_str()
          ->check(CLI::Range(1, 256));
      app.add_option("--web-max-message", a->web_limits.max_message,
                     "largest WebSocket message in bytes (a larger one closes the connection)")
          ->capture_default_str()
          ->check(CLI::Range(64, 1 << 20));
      app.add_option("--web-max-rate", a->web_limits.max_rate,
                     "WebSocket messages a second per connection (the rest are dropped)")
          ->capture_default_str()
          ->check(ap::tool::FiniteRange(1, 100000));
      app.add_option("--web-idle-timeout", a->web_limits.idle_timeout_s,
                     "close a WebSocket that sends nothing for S seconds")
          ->capture_default_str()
          ->check(ap::tool::FiniteRange(0.1, 86400));
      a->engine.Add(app);
      app.add_option("--duration", a->duration, "stop after S seconds (0: run until Ctrl-C)");
      app.add_option("--max-frames", a->max_frames, "stop after N input frames");
      app.add_option("--log-every", a->log_every, "a status line every S seconds (0: none)")
          ->capture_default_str();
      app.add_flag("--log-frames", a->log_frames, "one line per pose sent, with its latency");
      app.footer(
          "Input: JSON lines {\"v\":1,\"t\":s,\"head\":{\"p\":[x,y,z],\"q\":[w,x,y,z]},"
          "\"left\":..,\"right\":..}\n"
          "  or OSC /avatarposer/tracker ,sfffffff + /avatarposer/frame ,d (docs/serve.md).\n"
          "Examples:\n"
          "  avatarposer serve --calibration configs/calibration.json --height 1.80\n"
          "  avatarposer serve --coords unity --vrchat 192.168.1.20:9000 --no-vmc\n"
          "  avatarposer serve --listen 0.0.0.0 --vrchat sender:9000 --vmc sender:39539 --tpose 3\n"
          "  avatarposer serve --listen 0.0.0.0 --allow 192.168.1.0/24 --shared-key-file ~/ap.key "
          "--web 8443 --vrchat sender:9000   (a Quest on a home network)\n"
          "  avatarposer serve --listen 0.0.0.0 --web 8443 --vrchat sender:9000   (the page: "
          "https://THIS-PC:8443/)\n"
          "  avatarposer serve --web 8080 --web-plain   (adb reverse tcp:8080 tcp:8080; "
          "http://localhost:8080/)");
      return [a] {
        ap::serve::ServeOptions o;
        o.listen_host = a->listen;
        o.json_port = a->port;
        o.osc_port = a->osc_port;
        o.vrchat = a->no_vrchat ? "" : a->vrchat;
        o.vmc = a->no_vmc ? "" : a->vmc;
        const ap::MethodOptions mo = a->method.Options(a->engine.Load());
        std::string host;  // the addresses are checked before the model is loaded
        int port = 0;
        for (const auto& [flag, value] : {std::pair{"--vrchat", o.vrchat}, {"--vmc", o.vmc}}) {
          try {
            if (!value.empty()) ap::serve::ParseHostPort(value, &host, &port);
          } catch (const ap::Error& e) {
            throw ap::tool::UsageError(std::string(flag) + ": " + e.what());
          }
        }
        o.access = a->access;
        for (const std::string& net : a->allow) {
          try {
            o.access.allow.push_back(ap::serve::Cidr::Parse(net));
          } catch (const ap::Error& e) {
            throw ap::tool::UsageError(std::string("--allow: ") + e.what());
          }
        }
        if (!a->shared_key.empty() && !a->shared_key_file.empty())
          throw ap::tool::UsageError("give --shared-key or --shared-key-file, not both");
        o.access.key =
            a->shared_key_file.empty() ? a->shared_key : ap::serve::ReadKeyFile(a->shared_key_file);
        if (!a->bind_users.empty()) o.access.bind_users = a->bind_users == "on" ? 1 : 0;
        o.user_timeout_s = a->user_timeout;
        o.vrchat_head = !a->no_head;
        o.in = ap::ParseCoords(a->coords);
        o.out = ap::ParseCoords(a->out_coords);
        ap::Calibration cal;  // the default devices, size unknown
        if (!a->calibration.empty()) cal = ap::LoadCalibration(a->calibration);
        if (a->stature > 0) {
          cal.user = ap::UserSizeFromStature(a->stature, a->arm_span);
        } else if (a->arm_span > 0) {
          throw ap::tool::UsageError("--arm-span needs --height");
        }
        o.tpose_s = a->tpose;
        o.duration_s = a->duration;
        o.max_frames = a->max_frames;
        o.log_every_s = a->log_every;
        o.log_frames = a->log_frames;
        if (a->web >= 0) {
          if (a->cert.empty() != a->key.empty())
            throw ap::tool::UsageError("--cert and --key go together");
          if (a->web_plain && !a->cert.empty())
            throw ap::tool::UsageError("--web-plain serves no TLS: leave out --cert and --key");
          o.web = a->web_limits;
          o.web.port = a->web;
          o.web.root = a->web_root.empty() ? DefaultWebRoot() : a->web_root;
          o.web.plain = a->web_plain;
          o.web.cert = a->cert;
          o.web.key = a->key;
        } else if (!a->web_root.empty() || !a->cert.empty() || !a->key.empty() || a->web_plain) {
          throw ap::tool::UsageError("--web-root, --cert, --key and --web-plain need --web PORT");
        }
        ap::EngineOptions eo = a->engine.Options();
        eo.floor_y = cal.floor_height;
        eo.calibration = cal;
        const ap::PoseMethod method = ap::MakePoseMethod(mo);
        std::fprintf(stderr, "serve: %s\n", method.description.c_str());
        ap::serve::Server server(ap::MakeEngineGroup(method, a->max_users, eo), o);
        g_stop.store(false);
        std::signal(SIGINT, OnSignal);
        std::signal(SIGTERM, OnSignal);
        server.Run(&g_stop);
        std::signal(SIGINT, SIG_DFL);
        std::signal(SIGTERM, SIG_DFL);
        return 0;
      };
    });

}  // namespace
#endif  // AP_HAVE_SERVE
