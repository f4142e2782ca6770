// libFuzzer target for serve's input path (serve/server.h): a sequence of datagrams, each JSON
// lines or an OSC packet from one of four source addresses (or in-process), through the access
// checks (serve/access.h: --allow, the shared key "k", users bound to their source, per-source
// limits, each now and then), the parsers, the plausibility checks, calibration (a T-pose
// capture now and then) and the pose engine to the VRChat and VMC senders. Nothing may crash,
// and every datagram is either used or counted as bad or refused.
#include <fuzzer/FuzzedDataProvider.h>

#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <memory>
#include <string>
#include <vector>

#include "core/error.h"
#include "runtime/engine_group.h"
#include "runtime/procedural_pose.h"
#include "serve/server.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  FuzzedDataProvider in(data, size);
  ap::serve::ServeOptions o;
  o.json_port = 0;
  o.osc_port = 0;
  // Now and then the senders too (to the discard port): they format and send every message,
  // which costs ~60 datagrams a pose, so most inputs leave them out and fuzz the input side.
  const bool outputs = in.ConsumeIntegralInRange<int>(0, 7) == 0;
  o.vrchat = outputs ? "127.0.0.1:9" : "";
  o.vmc = outputs ? "127.0.0.1:9" : "";
  o.tpose_s = in.ConsumeBool() ? in.ConsumeFloatingPointInRange<double>(0, 1) : 0;
  o.in = in.ConsumeBool() ? ap::Coords::kOpenXr : ap::Coords::kUnity;
  o.log_every_s = 0;
  o.log = [](const std::string&) {};
  const int access = in.ConsumeIntegralInRange<int>(0, 3);
  if (access & 1) o.access.key = "k";
  if (access & 2) {
    o.access.allow = {ap::serve::Cidr::Parse("127.0.0.0/30")};  // sources 1-3 of 1-4
    o.access.bind_users = 1;
    o.access.users_per_source = 2;
    o.access.joins_per_s = 1;
    o.access.frames_per_s = 100;
  }
  std::vector<std::unique_ptr<ap::PoseEngine>> engines;
  for (int i = 0; i < 3; ++i) engines.push_back(ap::MakeProceduralEngine());
  ap::serve::Server server(std::make_unique<ap::EngineGroup>(std::move(engines)), o);
  long datagrams = 0;
  while (in.remaining_bytes() > 0 && datagrams < 256) {
    const bool osc = in.ConsumeBool();
    const int source = in.ConsumeIntegralInRange<int>(0, 4);  // 0: in-process (no address)
    sockaddr_in from{};
    from.sin_family = AF_INET;
    from.sin_addr.s_addr = htonl(0x7f000000u + static_cast<std::uint32_t>(source));
    from.sin_port = htons(static_cast<std::uint16_t>(5000 + source));
    std::string bytes = in.ConsumeRandomLengthString(2048);
    ++datagrams;
    if (osc)
      server.HandleOscDatagram(bytes.data(), bytes.size(), source ? &from : nullptr);
    else
      server.HandleJsonDatagram(bytes.data(), bytes.size(), ap::serve::Server::Clock::now(),
                                source ? &from : nullptr);
  }
  const ap::serve::ServeStats& s = server.stats();
  if (s.poses_sent > s.json_frames + s.osc_frames || server.num_users() > 3) std::abort();
  if ((access & 2) == 0 &&
      s.refused_not_allowed + s.refused_rate + s.refused_owner + s.refused_joins)
    std::abort();
  return 0;
}
