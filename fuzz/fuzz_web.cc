// libFuzzer target for serve --web's input path without sockets (serve/web_bridge.h,
// serve/web_files.h): request paths through ResolveWebPath against a page folder with links in
// and out of it, and WebSocket fragments of up to four connections through WebReceiver (joining,
// the size bound, the rate limit) into Server::HandleWebEvent, the parser, the plausibility checks
// and the pose engine, as the bridge's thread hands them over. Nothing may crash; a path that
// resolves must be a regular page file inside the folder; every frame is used or counted. Users
// are bound to their connection (serve/access.h); a connection may close (the bridge's kClosed
// event: its users leave) and its number is then used again.
// Input: records of [kind][time step ms][length, 2 bytes LE][bytes]; kind bit 0: 0 a request
// path, 1 a WebSocket fragment; bit 1 final; bit 2 binary; bits 3-4 the connection; bit 5 (with
// bit 0): the connection closes instead.
#include <sys/stat.h>
#include <unistd.h>

#include <climits>
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <memory>
#include <string>
#include <vector>

#include "runtime/engine_group.h"
#include "runtime/procedural_pose.h"
#include "serve/server.h"
#include "serve/web_bridge.h"
#include "serve/web_files.h"

namespace {

std::string g_root, g_outside;

void Touch(const std::string& path) { std::ofstream(path) << "x"; }

}  // namespace

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  char dir[] = "/tmp/ap-fuzz-web-XXXXXX";
  if (!mkdtemp(dir)) std::abort();
  const std::string base = dir, page = base + "/page";
  mkdir(page.c_str(), 0700);
  mkdir((page + "/sub").c_str(), 0700);
  mkdir((page + "/.git").c_str(), 0700);
  for (const char* f : {"/index.html", "/app.js", "/m.mjs", "/r.wasm", "/w.safetensors",
                        "/sub/index.html", "/.git/config.json", "/notes.sh"})
    Touch(page + f);
  Touch(base + "/secret.js");
  if (symlink((base + "/secret.js").c_str(), (page + "/out.js").c_str()) != 0 ||
      symlink(base.c_str(), (page + "/up").c_str()) != 0 ||
      symlink((page + "/app.js").c_str(), (page + "/in.js").c_str()) != 0 ||
      symlink((page + "/notes.sh").c_str(), (page + "/notes.js").c_str()) != 0)
    std::abort();
  g_root = ap::serve::CanonicalWebRoot(page);
  g_outside = ap::serve::CanonicalWebRoot(base);
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  ap::serve::ServeOptions o;
  o.json_port = 0;
  o.osc_port = -1;
  o.vrchat.clear();
  o.vmc.clear();
  o.log_every_s = 0;
  o.log = [](const std::string&) {};
  o.access.bind_users = 1;
  std::vector<std::unique_ptr<ap::PoseEngine>> engines;
  for (int i = 0; i < 2; ++i) engines.push_back(ap::MakeProceduralEngine());
  ap::serve::Server server(std::make_unique<ap::EngineGroup>(std::move(engines)), o);
  ap::serve::WebReceiver rx[4] = {{1024, 50}, {1024, 50}, {1024, 50}, {1024, 50}};
  double now_s = 0;
  long messages = 0, binary = 0;
  std::size_t at = 0;
  while (at + 4 <= size) {
    const std::uint8_t kind = data[at];
    now_s += data[at + 1] / 1000.0;
    std::size_t n = data[at + 2] | (std::size_t{data[at + 3]} << 8);
    at += 4;
    n = std::min(n, size - at);
    const std::string bytes(reinterpret_cast<const char*>(data + at), n);
    at += n;
    if ((kind & 1) == 0) {
      const ap::serve::WebFile f = ap::serve::ResolveWebPath(g_root, bytes);
      if (f.status == 200) {
        struct stat st {};
        char real[PATH_MAX];
        if (f.path.compare(0, g_root.size() + 1, g_root + "/") != 0 || !f.mime ||
            !realpath(f.path.c_str(), real) || f.path != real || stat(real, &st) != 0 ||
            !S_ISREG(st.st_mode) || f.path.find("/.") != std::string::npos)
          std::abort();
      } else if (f.status != 403 && f.status != 404) {
        std::abort();
      }
      continue;
    }
    const int connection = (kind >> 3) & 3;
    if (kind & 32) {
      ap::serve::WebBridge::Event closed;
      closed.kind = ap::serve::WebBridge::Event::Kind::kClosed;
      closed.connection = connection + 1;
      server.HandleWebEvent(closed);
      rx[connection] = ap::serve::WebReceiver(1024, 50);
      continue;
    }
    const bool final = kind & 2, is_binary = kind & 4;
    const auto r = rx[connection].Receive(bytes.data(), bytes.size(), final, is_binary, now_s);
    if (r != ap::serve::WebReceiver::Result::kText && r != ap::serve::WebReceiver::Result::kBinary)
      continue;
    if (rx[connection].message().size() > 1024) std::abort();
    ap::serve::WebBridge::Event e;
    e.kind = r == ap::serve::WebReceiver::Result::kText
                 ? ap::serve::WebBridge::Event::Kind::kText
                 : ap::serve::WebBridge::Event::Kind::kBinary;
    e.connection = connection + 1;
    e.text = rx[connection].message();
    e.received = ap::serve::Server::Clock::now();
    e.peer.sin_family = AF_INET;
    e.peer.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    server.HandleWebEvent(e);
    ++messages;
    binary += is_binary;
  }
  const ap::serve::ServeStats& s = server.stats();
  if (s.poses_sent > s.web_frames || s.json_frames != 0 || s.bad_messages < binary ||
      server.num_users() > 2 || (messages == 0 && s.web_frames != 0))
    std::abort();
  return 0;
}
