// libFuzzer target for serve's input path (serve/server.h): a sequence of datagrams, each JSON
// lines or an OSC packet, through the parsers, the plausibility checks, calibration (a T-pose
// capture now and then) and the pose engine to the VRChat and VMC senders. Nothing may crash,
// and every datagram is either used or counted as bad.
#include <fuzzer/FuzzedDataProvider.h>

#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <string>
#include <vector>

#include "core/error.h"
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
  ap::serve::Server server(ap::MakeProceduralEngine(), o);
  long datagrams = 0;
  while (in.remaining_bytes() > 0 && datagrams < 256) {
    const bool osc = in.ConsumeBool();
    std::string bytes = in.ConsumeRandomLengthString(2048);
    ++datagrams;
    if (osc)
      server.HandleOscDatagram(bytes.data(), bytes.size());
    else
      server.HandleJsonDatagram(bytes.data(), bytes.size(), ap::serve::Server::Clock::now());
  }
  const ap::serve::ServeStats& s = server.stats();
  if (s.poses_sent > s.json_frames + s.osc_frames) std::abort();
  return 0;
}
