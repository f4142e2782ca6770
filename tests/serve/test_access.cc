// serve on a shared network (src/serve/access.h): --allow networks, the shared key in JSON, OSC
// and WebSocket frames, users bound to the source that made them, and the per-source limits
// that keep a flood of made-up names from one host (127.0.0.1) from taking the place of a real
// user on another (127.0.0.2), over real loopback sockets.
#include <arpa/inet.h>
#include <gtest/gtest.h>
#include <lo/lo.h>
#include <sys/socket.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cstdlib>
#include <fstream>
#include <thread>

#include "../file_fixtures.h"
#include "../runtime/network_fixture.h"
#include "core/error.h"
#include "runtime/engine_group.h"
#include "runtime/procedural_pose.h"
#include "serve/access.h"
#include "serve/server.h"

namespace ap::serve {
namespace {

in_addr Ip(const char* text) {
  in_addr a{};
  inet_pton(AF_INET, text, &a);
  return a;
}

sockaddr_in Address(const char* ip, int port) {
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr = Ip(ip);
  a.sin_port = htons(static_cast<std::uint16_t>(port));
  return a;
}

// A JSON frame of `user` at x, time t, with `key` ("" : none).
std::string Line(const std::string& user, double x, double t, const std::string& key = "") {
  char line[700];
  std::snprintf(
      line, sizeof line,
      "{\"v\":1,\"user\":\"%s\",%s\"t\":%.17g,\"head\":{\"p\":[%g,1.6,0],\"q\":[1,0,0,0]},"
      "\"left\":{\"p\":[%g,1.4,-0.1],\"q\":[1,0,0,0]},"
      "\"right\":{\"p\":[%g,1.4,-0.1],\"q\":[1,0,0,0]}}\n",
      user.c_str(), key.empty() ? "" : ("\"key\":\"" + key + "\",").c_str(), t, x, x - 0.6,
      x + 0.6);
  return line;
}

ServeOptions Options(std::string* log) {
  ServeOptions o;
  o.json_port = 0;
  o.osc_port = 0;
  o.vrchat.clear();
  o.vmc.clear();
  o.log_every_s = 0;
  o.log = [log](const std::string& line) { *log += line + "\n"; };
  return o;
}

TEST(Access, CidrNetworksParseAndMatch) {
  const Cidr home = Cidr::Parse("192.168.1.0/24");
  EXPECT_TRUE(home.Contains(Ip("192.168.1.77")));
  EXPECT_FALSE(home.Contains(Ip("192.168.2.1")));
  EXPECT_TRUE(Cidr::Parse("192.168.1.99/24").Contains(Ip("192.168.1.1")));  // host bits ignored
  EXPECT_TRUE(Cidr::Parse("10.1.2.3").Contains(Ip("10.1.2.3")));
  EXPECT_FALSE(Cidr::Parse("10.1.2.3").Contains(Ip("10.1.2.4")));
  EXPECT_TRUE(Cidr::Parse("0.0.0.0/0").Contains(Ip("8.8.8.8")));
  for (const char* bad : {"1.2.3", "10.0.0.0/33", "a/8", "10.0.0.0/", "10.0.0.0/-1", "", "::1"})
    EXPECT_THROW(Cidr::Parse(bad), Error) << bad;
  const std::vector<Cidr> allow = {home, Cidr::Parse("10.0.0.5")};
  const sockaddr_in in = Address("10.0.0.5", 1), out = Address("10.0.0.6", 1);
  EXPECT_TRUE(AllowedSource(allow, &in));
  EXPECT_FALSE(AllowedSource(allow, &out));
  EXPECT_TRUE(AllowedSource({}, &out));
  EXPECT_TRUE(AllowedSource(allow, nullptr));
}

TEST(Access, TheKeyIsComparedWholeAndReadFromItsFile) {
  EXPECT_TRUE(KeyMatches("s3cret-key", "s3cret-key"));
  for (const char* other : {"", "s3cret-ke", "s3cret-key ", "S3cret-key", "s3cret-kez"})
    EXPECT_FALSE(KeyMatches(other, "s3cret-key")) << other;
  ap::test::TempDir dir("ap_key");
  std::ofstream(dir / "key") << "  s3cret-key \n second line\n";
  EXPECT_EQ(ReadKeyFile(dir / "key"), "s3cret-key");
  std::ofstream(dir / "empty") << " \n";
  EXPECT_THROW(ReadKeyFile(dir / "empty"), Error);
  EXPECT_THROW(ReadKeyFile(dir / "missing"), Error);
}

TEST(Access, DefaultsAreOpenOnLoopbackAndLimitedElsewhere) {
  for (const char* local : {"127.0.0.1", "localhost", "127.0.0.2"}) {
    const AccessOptions o = ResolveAccess({}, local);
    EXPECT_EQ(o.bind_users, 0) << local;
    EXPECT_EQ(o.users_per_source, 0);
    EXPECT_EQ(o.joins_per_s, 0);
    EXPECT_EQ(o.frames_per_s, 0);
  }
  const AccessOptions shared = ResolveAccess({}, "0.0.0.0");
  EXPECT_EQ(shared.bind_users, 1);
  EXPECT_EQ(shared.users_per_source, AccessOptions::kUsersPerSource);
  EXPECT_EQ(shared.joins_per_s, AccessOptions::kJoinsPerSecond);
  EXPECT_EQ(shared.frames_per_s, AccessOptions::kFramesPerSecond);
  AccessOptions given;
  given.users_per_source = 0;
  given.frames_per_s = 90;
  const AccessOptions kept = ResolveAccess(given, "192.168.1.10");
  EXPECT_EQ(kept.users_per_source, 0);
  EXPECT_EQ(kept.frames_per_s, 90);
}

TEST(Access, PerSourceBucketsLimitFramesAndJoins) {
  AccessOptions o;
  o.frames_per_s = 10;
  o.users_per_source = 2;
  o.joins_per_s = 1;
  Access access(o);
  const auto t0 = Access::Clock::now();
  const sockaddr_in a = Address("127.0.0.1", 1), b = Address("127.0.0.2", 1);
  int passed = 0;
  for (int k = 0; k < 30; ++k) passed += access.Frame(&a, false, "", t0) == Access::Verdict::kOk;
  EXPECT_EQ(passed, 10);                                             // a bucket of one second
  EXPECT_EQ(access.Frame(&b, false, "", t0), Access::Verdict::kOk);  // another source's own
  EXPECT_EQ(access.Frame(&a, false, "", t0 + std::chrono::milliseconds(300)),
            Access::Verdict::kOk);  // refilled: 3 more
  EXPECT_TRUE(access.Join(&a, 0, t0));
  EXPECT_TRUE(access.Join(&a, 1, t0));
  EXPECT_FALSE(access.Join(&a, 2, t0 + std::chrono::seconds(5)));  // holds its 2
  EXPECT_FALSE(access.Join(&a, 1, t0));                            // no join left this second
  EXPECT_TRUE(access.Join(&a, 1, t0 + std::chrono::seconds(2)));
  EXPECT_TRUE(access.Join(nullptr, 100, t0));
  o.key = "k";
  Access keyed(o);
  EXPECT_EQ(keyed.Frame(&b, false, "", t0), Access::Verdict::kBadKey);
  EXPECT_EQ(keyed.Frame(&b, true, "K", t0), Access::Verdict::kBadKey);
  EXPECT_EQ(keyed.Frame(&b, true, "k", t0), Access::Verdict::kOk);
}

// One OSC packet: a bundle of /avatarposer/key (when `key` is given) and a frame of `user`.
std::vector<char> OscBundle(const char* key, const std::string& user, double t) {
  lo_bundle bundle = lo_bundle_new(LO_TT_IMMEDIATE);
  if (key) {
    lo_message k = lo_message_new();
    lo_message_add_string(k, key);
    lo_bundle_add_message(bundle, "/avatarposer/key", k);
  }
  const char* names[3] = {"head", "left", "right"};
  const float xs[3] = {0.0f, -0.6f, 0.6f};
  for (int i = 0; i < 3; ++i) {
    lo_message m = lo_message_new();
    lo_message_add(m, "ssfffffff", user.c_str(), names[i], xs[i], 1.5f, 0.0f, 1.0f, 0.0f, 0.0f,
                   0.0f);
    lo_bundle_add_message(bundle, "/avatarposer/tracker", m);
  }
  lo_message f = lo_message_new();
  lo_message_add(f, "sd", user.c_str(), t);
  lo_bundle_add_message(bundle, "/avatarposer/frame", f);
  std::size_t size = 0;
  void* bytes = lo_bundle_serialise(bundle, nullptr, &size);
  std::vector<char> out(static_cast<char*>(bytes), static_cast<char*>(bytes) + size);
  std::free(bytes);
  lo_bundle_free_recursive(bundle);
  return out;
}

TEST(ServerAccess, FramesMustCarryTheSharedKeyInEveryProtocol) {
  std::string log;
  ServeOptions o = Options(&log);
  o.access.key = "s3cret";
  Server server(MakeProceduralEngine(), o);
  const auto now = Server::Clock::now();
  const sockaddr_in from = Address("127.0.0.1", 5000);
  // JSON: none, a wrong one, the key.
  for (const char* key : {"", "s3creT", "s3cret"}) {
    const std::string l = Line("a", 0, 0.1, key);
    server.HandleJsonDatagram(l.data(), l.size(), now, &from);
  }
  EXPECT_EQ(server.stats().refused_key, 2);
  EXPECT_EQ(server.stats().json_frames, 1);
  EXPECT_EQ(server.stats().poses_sent, 1);
  const std::string not_string = "{\"v\":1,\"key\":7,\"head\":null}";
  server.HandleJsonDatagram(not_string.data(), not_string.size(), now, &from);
  EXPECT_EQ(server.stats().bad_messages, 1);
  // OSC: the key first in the bundle; none or a wrong one drops the trackers and the frame.
  for (const char* key : {static_cast<const char*>(nullptr), "wrong", "s3cret"}) {
    std::vector<char> b = OscBundle(key, "a", 0.2);
    server.HandleOscDatagram(b.data(), b.size(), &from);
  }
  EXPECT_EQ(server.stats().osc_frames, 1);
  EXPECT_EQ(server.stats().refused_key, 2 + 2 * 4);  // 3 trackers and a frame, twice
  EXPECT_TRUE(server.engine("a")->pose().tracking);
  // A WebSocket message is a JSON datagram: the same "key".
  WebBridge::Event e;
  e.kind = WebBridge::Event::Kind::kText;
  e.connection = 1;
  e.peer = from;
  e.received = now;
  e.text = Line("a", 0, 0.3);
  server.HandleWebEvent(e);
  e.text = Line("a", 0, 0.4, "s3cret");
  server.HandleWebEvent(e);
  EXPECT_EQ(server.stats().web_frames, 1);
  EXPECT_EQ(server.stats().refused_key, 11);
  EXPECT_NE(log.find("a json frame from 127.0.0.1:5000 dropped: it carries no shared key"),
            std::string::npos)
      << log;
}

TEST(ServerAccess, AUserBelongsToTheSourceThatMadeItUntilItTimesOut) {
  std::string log;
  ServeOptions o = Options(&log);
  o.access.bind_users = 1;
  o.user_timeout_s = 1;
  EngineOptions eo;
  eo.calibration = Calibration{};
  std::vector<std::unique_ptr<PoseEngine>> engines;
  for (int i = 0; i < 3; ++i) engines.push_back(MakeProceduralEngine());
  Server server(std::make_unique<EngineGroup>(std::move(engines)), o);
  const auto t0 = Server::Clock::now();
  const sockaddr_in alice = Address("127.0.0.1", 5000), other_host = Address("127.0.0.2", 5000),
                    other_port = Address("127.0.0.1", 5001);
  for (int k = 0; k < 5; ++k) {
    const std::string l = Line("alice", 0, k / 60.0);
    server.HandleJsonDatagram(l.data(), l.size(), t0, &alice);
  }
  // Another host, or another port of the same one, writes alice's frames 3 m away: dropped.
  for (const sockaddr_in* from : {&other_host, &other_port}) {
    const std::string l = Line("alice", 3, 5 / 60.0);
    server.HandleJsonDatagram(l.data(), l.size(), t0, from);
  }
  std::vector<char> b = OscBundle(nullptr, "alice", 0.2);
  server.HandleOscDatagram(b.data(), b.size(), &other_host);
  EXPECT_EQ(server.stats().refused_owner, 3);
  EXPECT_EQ(server.stats().poses_sent, 5);
  EXPECT_LT(std::abs(server.engine("alice")->pose().position[15].x()), 0.2);
  EXPECT_NE(log.find("a frame for user 'alice' from 127.0.0.2:5000 dropped: the user belongs to "
                     "127.0.0.1:5000"),
            std::string::npos)
      << log;
  // After the timeout the binding is gone: the other host makes alice anew.
  const std::string l = Line("alice", 3, 0.5);
  server.HandleJsonDatagram(l.data(), l.size(), t0 + std::chrono::seconds(2), &other_host);
  EXPECT_EQ(server.stats().refused_owner, 3);
  EXPECT_EQ(server.stats().users_left, 1);
  EXPECT_GT(std::abs(server.engine("alice")->pose().position[15].x()), 2.5);
  // A WebSocket user belongs to its connection; it leaves when the connection closes.
  WebBridge::Event e;
  e.kind = WebBridge::Event::Kind::kText;
  e.peer = alice;
  e.received = t0 + std::chrono::seconds(2);
  for (long c : {1L, 2L}) {
    e.connection = c;
    e.text = Line("quest", 0, 0.1 * static_cast<double>(c));
    server.HandleWebEvent(e);
  }
  EXPECT_EQ(server.stats().refused_owner, 4);
  WebBridge::Event closed;
  closed.kind = WebBridge::Event::Kind::kClosed;
  closed.connection = 1;
  server.HandleWebEvent(closed);
  EXPECT_EQ(server.engine("quest"), nullptr);
  e.text = Line("quest", 0, 0.3);
  server.HandleWebEvent(e);  // connection 2
  EXPECT_NE(server.engine("quest"), nullptr);
  EXPECT_EQ(server.stats().refused_owner, 4);
}

// Open OSC frames (trackers sent, no frame message yet) are bounded per source IP, so one host
// cannot keep another's frames from opening.
TEST(ServerAccess, OneSourcesOpenOscFramesAreBounded) {
  std::string log;
  ServeOptions o = Options(&log);
  o.access.users_per_source = 2;
  std::vector<std::unique_ptr<PoseEngine>> engines;  // 9 open frames in all
  for (int i = 0; i < 4; ++i) engines.push_back(MakeProceduralEngine());
  Server server(std::make_unique<EngineGroup>(std::move(engines)), o);
  const sockaddr_in flood = Address("127.0.0.1", 5000), real = Address("127.0.0.2", 5000);
  for (int i = 0; i < 10; ++i) {
    lo_message m = lo_message_new();
    lo_message_add(m, "ssfffffff", ("fake-" + std::to_string(i)).c_str(), "head", 0.0f, 1.5f, 0.0f,
                   1.0f, 0.0f, 0.0f, 0.0f);
    std::size_t size = 0;
    void* bytes = lo_message_serialise(m, "/avatarposer/tracker", nullptr, &size);
    server.HandleOscDatagram(static_cast<char*>(bytes), size, &flood);
    std::free(bytes);
    lo_message_free(m);
  }
  EXPECT_EQ(server.stats().bad_messages, 10 - 3);  // up to users_per_source + 1 open
  std::vector<char> b = OscBundle(nullptr, "real", 0.1);
  server.HandleOscDatagram(b.data(), b.size(), &real);
  EXPECT_EQ(server.stats().bad_messages, 7);
  ASSERT_NE(server.engine("real"), nullptr);
  EXPECT_TRUE(server.engine("real")->pose().tracking);
}

// A UDP socket bound to ip (any port) that sends to 127.0.0.1:port.
struct Sender {
  Sender(const char* ip, int port) {
    fd = socket(AF_INET, SOCK_DGRAM | SOCK_CLOEXEC, 0);
    sockaddr_in self = Address(ip, 0);
    ok = bind(fd, reinterpret_cast<sockaddr*>(&self), sizeof self) == 0;
    to = Address("127.0.0.1", port);
  }
  ~Sender() { close(fd); }
  void Send(const std::string& bytes) const {
    sendto(fd, bytes.data(), bytes.size(), 0, reinterpret_cast<const sockaddr*>(&to), sizeof to);
  }
  void Send(const std::vector<char>& bytes) const { Send(std::string(bytes.begin(), bytes.end())); }
  int fd = -1;
  bool ok = false;
  sockaddr_in to{};
};

TEST(ServerAccess, SourcesOutsideAllowAreDroppedOnEveryInput) {
  std::string log;
  ServeOptions o = Options(&log);
  o.access.allow = {Cidr::Parse("127.0.0.2/32")};
  o.duration_s = 0.5;
  Server server(MakeProceduralEngine(), o);
  const Sender in("127.0.0.2", server.json_port()), out("127.0.0.1", server.json_port());
  const Sender osc_in("127.0.0.2", server.osc_port()), osc_out("127.0.0.1", server.osc_port());
  ASSERT_TRUE(in.ok && out.ok && osc_in.ok && osc_out.ok);
  for (int k = 0; k < 3; ++k) {
    in.Send(Line("in", 0, k / 60.0));
    out.Send(Line("out", 0, k / 60.0));
    out.Send(std::string("not even JSON"));
  }
  osc_in.Send(OscBundle(nullptr, "osc-in", 0.1));
  osc_out.Send(OscBundle(nullptr, "osc-out", 0.1));
  const ServeStats& st = server.Run();
  SCOPED_TRACE(log);
  EXPECT_EQ(st.json_frames, 3);
  EXPECT_EQ(st.osc_frames, 1);
  EXPECT_EQ(st.refused_not_allowed, 7);  // 6 JSON datagrams, 1 OSC packet
  EXPECT_EQ(st.bad_messages, 0);         // an outsider's garbage is not even parsed
  EXPECT_NE(server.engine("in"), nullptr);
  EXPECT_EQ(server.engine("out"), nullptr);
  EXPECT_NE(log.find("from outside --allow"), std::string::npos);
}

// 127.0.0.1 floods made-up names (16 new ones a datagram, 60 datagrams a second) while the real
// user on 127.0.0.2 sends 30 frames at 60 Hz; serve runs on its own thread with 16 places.
struct Flood {
  long real_poses = 0;
  ServeStats stats;
  std::string log;
};

Flood RunFlood(const AccessOptions& access) {
  Flood out;
  ServeOptions o = Options(&out.log);
  o.osc_port = -1;
  o.log_frames = true;
  o.access = access;
  std::vector<std::unique_ptr<PoseEngine>> engines;
  for (int i = 0; i < 16; ++i) engines.push_back(MakeProceduralEngine());
  Server server(std::make_unique<EngineGroup>(std::move(engines)), o);
  std::atomic<bool> stop{false};
  std::thread run([&] { server.Run(&stop); });
  const Sender flood("127.0.0.1", server.json_port()), real("127.0.0.2", server.json_port());
  if (!flood.ok || !real.ok) ADD_FAILURE() << "cannot bind 127.0.0.1 and 127.0.0.2";
  for (int k = 0; k < 30; ++k) {
    std::string names;
    for (int i = 0; i < 16; ++i) names += Line("fake-" + std::to_string(k * 16 + i), 1, k / 60.0);
    flood.Send(names);
    real.Send(Line("real", 0, k / 60.0));
    std::this_thread::sleep_for(std::chrono::milliseconds(16));
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  stop.store(true);
  run.join();
  out.stats = server.stats();
  for (std::size_t at = 0; (at = out.log.find("(user 'real', json", at)) != std::string::npos; ++at)
    ++out.real_poses;
  return out;
}

TEST(ServerAccess, AFloodOfMadeUpNamesFromOneHostLeavesTheRealUserTheirPlace) {
  // Without the limits (serve's loopback defaults) the flood takes every place first.
  const Flood open = RunFlood(ResolveAccess({}, "127.0.0.1"));
  EXPECT_EQ(open.real_poses, 0) << open.log.substr(0, 3000);
  EXPECT_GT(open.stats.frames_refused, 0);
  // With a shared network's defaults: the flooder holds 4 places, the real user gets every body.
  const Flood limited = RunFlood(ResolveAccess({}, "0.0.0.0"));
  SCOPED_TRACE(limited.log.substr(0, 3000));
  EXPECT_EQ(limited.real_poses, 30);
  EXPECT_EQ(limited.stats.users_joined, AccessOptions::kUsersPerSource + 1);
  EXPECT_EQ(limited.stats.frames_refused, 0);
  EXPECT_GE(limited.stats.refused_joins, 30 * 16 - AccessOptions::kUsersPerSource);
}

TEST(ServerAccess, OneSourcesFrameRateIsBounded) {
  std::string log;
  ServeOptions o = Options(&log);
  o.access.frames_per_s = 50;
  std::vector<std::unique_ptr<PoseEngine>> engines;
  for (int i = 0; i < 2; ++i) engines.push_back(MakeProceduralEngine());
  Server server(std::make_unique<EngineGroup>(std::move(engines)), o);
  const auto t0 = Server::Clock::now();
  const sockaddr_in flood = Address("127.0.0.1", 5000), real = Address("127.0.0.2", 5000);
  std::string burst;
  for (int k = 0; k < 200; ++k) burst += Line("u", 0, k / 1000.0);
  server.HandleJsonDatagram(burst.data(), burst.size(), t0, &flood);
  EXPECT_EQ(server.stats().json_frames, 50);
  EXPECT_EQ(server.stats().refused_rate, 150);
  const std::string l = Line("real", 0, 0.1);
  server.HandleJsonDatagram(l.data(), l.size(), t0, &real);
  EXPECT_EQ(server.stats().json_frames, 51);
  EXPECT_NE(server.engine("real"), nullptr);  // another source: a bucket of its own
  EXPECT_NE(log.find("more frames a second than --per-source-rate"), std::string::npos);
}

}  // namespace
}  // namespace ap::serve
