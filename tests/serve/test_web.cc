// The web bridge of serve --web (src/serve/web_*.h): page file resolution (no escapes from the
// folder), the WebSocket receive bounds, the body message, the certificate made once and kept,
// and Server with the bridge on a loopback port: HTTPS page files, refused paths, --cert/--key,
// WSS frames through the UDP path to VRChat OSC, bodies back on the socket, bad, oversized and
// too many messages, the connection limit and the idle timeout, --allow and the shared key.
#include <gtest/gtest.h>
#include <sys/stat.h>

#include <algorithm>
#include <atomic>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <set>
#include <thread>

#include "../file_fixtures.h"
#include "core/error.h"
#include "osc_receiver.h"
#include "runtime/procedural_pose.h"
#include "serve/server.h"
#include "serve/web_bridge.h"
#include "serve/web_cert.h"
#include "serve/web_files.h"
#include "web_client.h"

namespace ap::serve {
namespace {

namespace fs = std::filesystem;
using test::WebClient;

void Write(const std::string& path, const std::string& bytes) {
  std::ofstream(path, std::ios::binary) << bytes;
}

// A page folder: the files make web writes, a sub-folder, a hidden one, links in and out, and a
// secret beside the folder that no request may reach.
struct PageFolder {
  ap::test::TempDir dir{"ap_web"};
  std::string root = dir / "page";
  PageFolder() {
    fs::create_directories(root + "/sub");
    fs::create_directories(root + "/.git");
    Write(root + "/index.html", "<!doctype html><title>page</title>");
    Write(root + "/app.js", "export const a = 1;");
    Write(root + "/runtime.mjs", "export default 2;");
    Write(root + "/runtime.wasm", std::string("\0asm\1\0\0\0", 8));
    Write(root + "/model.safetensors", "weights");
    Write(root + "/style.css", "body{}");
    Write(root + "/sub/index.html", "<p>sub</p>");
    Write(root + "/.git/config", "secret");
    Write(root + "/notes.sh", "echo secret");
    Write(dir / "secret.js", "secret");
    fs::create_symlink(dir / "secret.js", root + "/out.js");
    fs::create_symlink(root + "/app.js", root + "/in.js");
    fs::create_symlink(dir.path(), root + "/up");
    fs::create_symlink(root + "/notes.sh", root + "/notes.js");
  }
};

TEST(WebFiles, ServesOnlyRegularPageFilesInsideTheFolder) {
  PageFolder page;
  const std::string root = CanonicalWebRoot(page.root);
  const auto status = [&](const std::string& path) { return ResolveWebPath(root, path).status; };
  EXPECT_EQ(ResolveWebPath(root, "/").path, root + "/index.html");
  EXPECT_EQ(ResolveWebPath(root, "/sub/").path, root + "/sub/index.html");
  EXPECT_EQ(ResolveWebPath(root, "//app.js").path, root + "/app.js");
  EXPECT_EQ(ResolveWebPath(root, "/in.js").path, root + "/app.js");  // a link inside is fine
  for (const char* p : {"/app.js", "/runtime.mjs", "/runtime.wasm", "/model.safetensors"})
    EXPECT_EQ(status(p), 200) << p;
  // Escapes and what is not a page file.
  EXPECT_EQ(status("/../secret.js"), 403);
  EXPECT_EQ(status("/sub/../../secret.js"), 403);
  EXPECT_EQ(status("/./app.js"), 403);
  EXPECT_EQ(status("/out.js"), 403);        // a link out of the folder
  EXPECT_EQ(status("/up/secret.js"), 403);  // a folder link out of it
  EXPECT_EQ(status("/notes.js"), 403);      // a link to a file of another type
  EXPECT_EQ(status("/.git/config"), 403);
  EXPECT_EQ(status("app.js"), 403);  // not absolute
  EXPECT_EQ(status("/a\\..\\secret.js"), 403);
  EXPECT_EQ(status(std::string("/app.js\0.html", 13)), 403);
  EXPECT_EQ(status("/notes.sh"), 404);  // no MIME type: not served
  EXPECT_EQ(status("/sub"), 404);       // a folder: no listing
  EXPECT_EQ(status("/missing.js"), 404);
  EXPECT_EQ(status("/" + std::string(2000, 'a') + ".js"), 403);
  EXPECT_STREQ(WebMimeType("a/b.wasm"), "application/wasm");
  EXPECT_STREQ(WebMimeType("b.mjs"), "text/javascript");
  EXPECT_STREQ(WebMimeType("m.safetensors"), "application/octet-stream");
  EXPECT_EQ(WebMimeType("a.js/b"), nullptr);
  EXPECT_THROW(CanonicalWebRoot(page.dir / "missing"), Error);
  EXPECT_THROW(CanonicalWebRoot(page.root + "/app.js"), Error);
}

TEST(WebReceiver, JoinsFragmentsBoundsTheSizeAndLimitsTheRate) {
  WebReceiver rx(16, 2);
  EXPECT_EQ(rx.Receive("abc", 3, false, false, 0), WebReceiver::Result::kPending);
  EXPECT_EQ(rx.Receive("def", 3, true, false, 0), WebReceiver::Result::kText);
  EXPECT_EQ(rx.message(), "abcdef");
  EXPECT_EQ(rx.Receive("x", 1, true, true, 0), WebReceiver::Result::kBinary);
  // The bucket held 2: the third message in the same instant is over the rate.
  EXPECT_EQ(rx.Receive("y", 1, true, false, 0), WebReceiver::Result::kRateLimited);
  EXPECT_EQ(rx.Receive("y", 1, true, false, 0.5), WebReceiver::Result::kText);  // refilled 1
  EXPECT_EQ(rx.Receive("0123456789", 10, false, false, 1), WebReceiver::Result::kPending);
  EXPECT_EQ(rx.Receive("0123456789", 10, true, false, 1), WebReceiver::Result::kTooBig);
  EXPECT_EQ(rx.Receive(std::string(16, 'a').data(), 16, true, false, 2),
            WebReceiver::Result::kText);
}

TEST(WebBody, PositionsAreInTheInputConvention) {
  BodyPose body;
  body.time = 1.5;
  for (std::size_t j = 0; j < body.position.size(); ++j)
    body.position[j] = Vec3(0.1 * static_cast<double>(j), 1.0, 0.25);
  const auto msg = nlohmann::json::parse(BodyMessage("al\"ice", body, Coords::kOpenXr));
  EXPECT_EQ(msg["v"], 1);
  EXPECT_EQ(msg["type"], "body");
  EXPECT_EQ(msg["user"], "al\"ice");
  EXPECT_DOUBLE_EQ(msg["t"].get<double>(), 1.5);
  EXPECT_EQ(msg["tracking"], true);
  ASSERT_EQ(msg["positions"].size(), 66u);
  // OpenXR is the project frame turned half about +Y: (x, y, z) -> (-x, y, -z).
  EXPECT_NEAR(msg["positions"][3 * 5].get<double>(), -0.5, 1e-5);
  EXPECT_NEAR(msg["positions"][3 * 5 + 1].get<double>(), 1.0, 1e-5);
  EXPECT_NEAR(msg["positions"][3 * 5 + 2].get<double>(), -0.25, 1e-5);
  const auto smpl = nlohmann::json::parse(BodyMessage("", body, Coords::kSmpl));
  EXPECT_NEAR(smpl["positions"][3 * 5].get<double>(), 0.5, 1e-5);
}

mode_t Mode(const std::string& path) {
  struct stat st {};
  stat(path.c_str(), &st);
  return st.st_mode & 0777;
}

TEST(WebCert, MadeOnceKeptAndReused) {
  ap::test::TempDir dir("ap_web_cert");
  const std::string where = dir / "config/avatarposer";
  const TlsFiles first = SelfSignedCert(where);
  EXPECT_TRUE(first.made);
  EXPECT_EQ(first.fingerprint.size(), 32u * 3 - 1);
  EXPECT_EQ(Mode(first.key), 0600u);
  EXPECT_EQ(Mode(where), 0700u);
  const TlsFiles second = SelfSignedCert(where);
  EXPECT_FALSE(second.made);
  EXPECT_EQ(second.fingerprint, first.fingerprint);
  // The SAN names localhost and 127.0.0.1 (openssl's own reading of the file).
  const std::string text = dir / "cert.txt";
  ASSERT_EQ(std::system(("openssl x509 -noout -text -in " + first.cert + " > " + text).c_str()), 0);
  const std::string printed = ap::test::Slurp(text);
  EXPECT_NE(printed.find("DNS:localhost"), std::string::npos) << printed;
  EXPECT_NE(printed.find("IP Address:127.0.0.1"), std::string::npos);
  // Unusable files are an error naming them, not silently replaced.
  Write(first.key, "not a key");
  try {
    SelfSignedCert(where);
    ADD_FAILURE() << "a broken key was accepted";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("web-key.pem"), std::string::npos) << e.what();
  }
  // A key that is not the certificate's.
  const TlsFiles other = SelfSignedCert(dir / "other");
  EXPECT_THROW(GivenCert(first.cert, other.key), Error);
  EXPECT_THROW(GivenCert(dir / "missing.pem", other.key), Error);
}

// A Server with the web bridge on a free loopback port, run on a thread until Stop().
struct WebServer {
  explicit WebServer(ServeOptions o) : server(MakeProceduralEngine(), std::move(o)) {
    thread = std::thread([this] { server.Run(&stop); });
  }
  ~WebServer() { Stop(); }
  const ServeStats& Stop() {
    stop.store(true);
    if (thread.joinable()) thread.join();
    return server.stats();
  }
  Server server;
  std::atomic<bool> stop{false};
  std::thread thread;
};

ServeOptions WebOptionsFor(const PageFolder& page, const std::string& cert_dir, std::string* log) {
  ServeOptions o;
  o.json_port = 0;
  o.osc_port = -1;
  o.vrchat.clear();
  o.vmc.clear();
  o.log_every_s = 0;
  o.web.port = 0;
  o.web.root = page.root;
  o.web.cert_dir = cert_dir;
  o.log = [log](const std::string& line) { *log += line + "\n"; };
  return o;
}

TEST(WebServe, PageAddressesNameWhatToOpen) {
  EXPECT_EQ(PageAddresses("https", "127.0.0.1", 8443),
            std::vector<std::string>{"https://127.0.0.1:8443/"});
  // Every interface: this machine's addresses, loopback among them, never 0.0.0.0 itself.
  const std::vector<std::string> all = PageAddresses("https", "0.0.0.0", 8443);
  EXPECT_NE(std::find(all.begin(), all.end(), "https://127.0.0.1:8443/"), all.end());
  EXPECT_EQ(std::find(all.begin(), all.end(), "https://0.0.0.0:8443/"), all.end());
}

TEST(WebServe, HttpsServesThePageFilesWithTheirTypes) {
  PageFolder page;
  std::string log;
  WebServer s(WebOptionsFor(page, page.dir / "cert", &log));
  const int port = s.server.web_port();
  ASSERT_GT(port, 0);
  const std::pair<const char*, const char*> files[] = {
      {"/", "text/html; charset=utf-8"},
      {"/app.js", "text/javascript"},
      {"/runtime.mjs", "text/javascript"},
      {"/runtime.wasm", "application/wasm"},
      {"/model.safetensors", "application/octet-stream"},
      {"/style.css", "text/css"},
      {"/app.js?v=2", "text/javascript"}};
  for (const auto& [path, type] : files) {
    WebClient c(port, true);
    ASSERT_TRUE(c.ok()) << path;
    EXPECT_EQ(c.fingerprint, s.server.web()->fingerprint());
    const WebClient::Response r = c.Get(path);
    EXPECT_EQ(r.status, 200) << path << "\n" << r.head;
    EXPECT_EQ(r.type, type) << path;
    const std::string file = std::string(path) == "/" ? "/index.html" : path;
    EXPECT_EQ(r.body, ap::test::Slurp(page.root + file.substr(0, file.find('?')))) << path;
  }
  // Plain HTTP on the TLS port is not served.
  WebClient plain(port, false);
  EXPECT_NE(plain.Get("/").status, 200);
  s.Stop();
  EXPECT_GE(s.server.stats().web.http_requests, 7);
}

TEST(WebServe, PathsOutOfTheFolderAreRefused) {
  PageFolder page;
  std::string log;
  WebServer s(WebOptionsFor(page, page.dir / "cert", &log));
  for (const char* path :
       {"/../secret.js", "/%2e%2e/secret.js", "/sub/../../secret.js", "/..%2fsecret.js",
        "/%2e%2e%2fsecret.js", "/out.js", "/up/secret.js", "/.git/config", "/sub", "/notes.sh",
        "/notes.js", "//etc/passwd", "/%00.html", "/missing.html"}) {
    WebClient c(s.server.web_port(), true);
    const WebClient::Response r = c.Get(path);
    EXPECT_TRUE(r.status == 403 || r.status == 404 || r.status == 400) << path << ": " << r.status;
    EXPECT_EQ(r.body.find("secret"), std::string::npos) << path;
  }
  // GET only.
  WebClient post(s.server.web_port(), true);
  EXPECT_EQ(post.Get("/index.html", "POST").status, 405);
  const ServeStats& st = s.Stop();
  EXPECT_GE(st.web.http_refused, 13) << log;
}

TEST(WebServe, TheCertificateIsMadeOnceAndReusedOnTheNextStart) {
  PageFolder page;
  std::string log;
  std::string seen[2];
  for (std::string& fp : seen) {
    WebServer s(WebOptionsFor(page, page.dir / "cert", &log));
    WebClient c(s.server.web_port(), true);
    ASSERT_TRUE(c.ok());
    fp = c.fingerprint;
    EXPECT_EQ(fp, s.server.web()->fingerprint());
  }
  EXPECT_FALSE(seen[0].empty());
  EXPECT_EQ(seen[0], seen[1]);
  // Made on the first start only, and the fingerprint logged for checking in the headset.
  EXPECT_EQ(log.find("made now"), log.rfind("made now")) << log;
  EXPECT_NE(log.find("SHA-256 fingerprint " + seen[0]), std::string::npos) << log;
}

TEST(WebServe, CertAndKeyGivenAreUsed) {
  PageFolder page;
  const std::string cert = page.dir / "mine.pem", key = page.dir / "mine.key";
  ASSERT_EQ(std::system(("openssl req -x509 -newkey rsa:2048 -nodes -days 2 -subj /CN=mine "
                         "-keyout " +
                         key + " -out " + cert + " 2>/dev/null")
                            .c_str()),
            0);
  const std::string expected = GivenCert(cert, key).fingerprint;
  std::string log;
  ServeOptions o = WebOptionsFor(page, page.dir / "cert", &log);
  o.web.cert = cert;
  o.web.key = key;
  WebServer s(o);
  WebClient c(s.server.web_port(), true);
  ASSERT_TRUE(c.ok());
  EXPECT_EQ(c.fingerprint, expected);
  EXPECT_EQ(c.Get("/app.js").status, 200);
  EXPECT_FALSE(fs::exists(page.dir / "cert/web-cert.pem"));  // no self-signed pair made
  // A key that is not the certificate's stops the start with a clear error.
  o.web.key = SelfSignedCert(page.dir / "cert").key;
  EXPECT_THROW(Server(MakeProceduralEngine(), o), Error);
}

TEST(WebServe, PlainHttpServesWithoutTls) {
  PageFolder page;
  std::string log;
  ServeOptions o = WebOptionsFor(page, page.dir / "cert", &log);
  o.web.plain = true;
  WebServer s(o);
  WebClient c(s.server.web_port(), false);
  const WebClient::Response r = c.Get("/runtime.wasm");
  EXPECT_EQ(r.status, 200);
  EXPECT_EQ(r.type, "application/wasm");
  EXPECT_TRUE(s.server.web()->fingerprint().empty());
  EXPECT_FALSE(fs::exists(page.dir / "cert"));
}

TEST(WebServe, AMissingPageFolderIsAClearStartupError) {
  PageFolder page;
  std::string log;
  ServeOptions o = WebOptionsFor(page, page.dir / "cert", &log);
  o.web.root = page.dir / "build-web";
  try {
    Server server(MakeProceduralEngine(), o);
    ADD_FAILURE() << "started without a page folder";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("build-web does not exist"), std::string::npos)
        << e.what();
  }
}

std::string Frame(double t, double head_x = 0, const std::string& user = "") {
  char line[512];
  std::snprintf(line, sizeof line,
                "{\"v\":1,\"t\":%.17g,%s\"head\":{\"p\":[%g,1.6,0],\"q\":[1,0,0,0]},"
                "\"left\":{\"p\":[-0.6,1.4,-0.1],\"q\":[1,0,0,0]},"
                "\"right\":{\"p\":[0.6,1.4,-0.1],\"q\":[1,0,0,0]}}",
                t, user.empty() ? "" : ("\"user\":\"" + user + "\",").c_str(), head_x);
  return line;
}

TEST(WebServe, WssFramesReachVrchatAndBodiesComeBack) {
  PageFolder page;
  Receiver vrchat, vmc;
  std::string log;
  ServeOptions o = WebOptionsFor(page, page.dir / "cert", &log);
  o.vrchat = "sender:" + std::to_string(vrchat.port());  // the connection's peer: 127.0.0.1
  o.vmc = vmc.hostport();
  o.log_frames = true;
  WebServer s(o);
  WebClient c(s.server.web_port(), true);
  ASSERT_TRUE(c.ok());
  ASSERT_TRUE(c.Upgrade());
  // Head 0.3 m to the user's right (OpenXR +X): the body's head comes back at +X too.
  std::vector<nlohmann::json> bodies;
  for (int k = 0; k < 6; ++k) {
    std::string message = Frame(k / 30.0, 0.3, "quest");
    if (k == 5) message += "\n" + Frame(k / 30.0 + 1 / 60.0, 0.3, "quest");  // two lines
    ASSERT_TRUE(c.SendFrame(message));
    const WebClient::Frame f = c.ReadText();
    ASSERT_EQ(f.opcode, 1) << log;
    bodies.push_back(nlohmann::json::parse(f.payload));
  }
  // The last message's second line may make a second body.
  const WebClient::Frame extra = c.ReadText(300);
  const ServeStats& st = s.Stop();
  SCOPED_TRACE(log);
  EXPECT_EQ(st.web_frames, 7);
  EXPECT_EQ(st.json_frames, 0);
  EXPECT_EQ(st.bad_messages, 0);
  EXPECT_EQ(st.poses_sent, static_cast<long>(bodies.size()) + (extra.opcode == 1 ? 1 : 0));
  for (const nlohmann::json& b : bodies) {
    EXPECT_EQ(b["type"], "body");
    EXPECT_EQ(b["user"], "quest");
    ASSERT_EQ(b["positions"].size(), 66u);
    const double head_x = b["positions"][15 * 3], head_y = b["positions"][15 * 3 + 1];
    const double pelvis_y = b["positions"][1];
    EXPECT_NEAR(head_x, 0.3, 0.05);
    EXPECT_NEAR(head_y, 1.6 - 0.07, 0.05);
    EXPECT_LT(pelvis_y, head_y - 0.3);
  }
  vrchat.Drain();
  vmc.Drain();
  std::set<std::string> paths;
  for (const Receiver::Msg& m : vrchat.got) paths.insert(m.path);
  EXPECT_TRUE(paths.count("/tracking/trackers/1/position")) << vrchat.got.size();
  EXPECT_TRUE(paths.count("/tracking/trackers/head/rotation"));
  EXPECT_EQ(vrchat.got.size(), static_cast<std::size_t>(st.vrchat_messages));
  EXPECT_GE(vmc.got.size(), 24u * bodies.size());
  const WebStats w = s.server.web()->stats();
  EXPECT_EQ(w.bodies_sent, st.poses_sent);
  EXPECT_EQ(w.latency_us.size(), static_cast<std::size_t>(w.bodies_sent));
  EXPECT_NE(log.find("websocket frame"), std::string::npos);
}

TEST(WebServe, BadBinaryAndOversizedMessagesAreCountedAndTheLastCloses) {
  PageFolder page;
  std::string log;
  ServeOptions o = WebOptionsFor(page, page.dir / "cert", &log);
  o.web.max_message = 1024;
  WebServer s(o);
  WebClient c(s.server.web_port(), true);
  ASSERT_TRUE(c.Upgrade());
  ASSERT_TRUE(c.SendFrame("{\"v\":9}"));
  ASSERT_TRUE(c.SendFrame("not json"));
  ASSERT_TRUE(c.SendFrame(std::string("\x01\x02", 2), 2));  // binary
  // A message in two fragments is one message: parsed once, a good frame.
  const std::string good = Frame(0.0);
  ASSERT_TRUE(c.SendFrame(good.substr(0, 10), 1, false));
  ASSERT_TRUE(c.SendFrame(good.substr(10), 0, true));
  ASSERT_EQ(c.ReadText().opcode, 1);
  // Over 1024 bytes: the connection is closed with 1009 (message too big).
  ASSERT_TRUE(c.SendFrame(std::string(600, ' '), 1, false));
  c.SendFrame(std::string(600, ' '), 0, true);
  const WebClient::Frame closed = c.ReadText();
  EXPECT_TRUE(closed.opcode == 8 || closed.opcode == -1);
  if (closed.opcode == 8) {
    ASSERT_GE(closed.payload.size(), 2u);
    EXPECT_EQ((static_cast<unsigned char>(closed.payload[0]) << 8) |
                  static_cast<unsigned char>(closed.payload[1]),
              1009);
  }
  EXPECT_EQ(c.ReadFrame(300).opcode, -1);
  const ServeStats& st = s.Stop();
  SCOPED_TRACE(log);
  EXPECT_EQ(st.bad_messages, 3);
  EXPECT_EQ(st.web_frames, 1);
  EXPECT_EQ(st.web.oversized, 1);
  EXPECT_NE(log.find("closed: a message over 1024 bytes"), std::string::npos);
}

TEST(WebServe, AWebSocketFromAnotherSitesPageIsRefused) {
  PageFolder page;
  std::string log;
  ServeOptions o = WebOptionsFor(page, page.dir / "cert", &log);
  {
    WebServer s(o);
    const int port = s.server.web_port();
    // The client says Host: localhost; a browser's page from this server says Origin
    // https://localhost (its scheme, host and port).
    for (const char* origin : {"https://localhost", "http://LocalHost"}) {
      WebClient c(port, true);
      EXPECT_TRUE(c.Upgrade("/ws", origin)) << origin;
    }
    for (const char* origin :
         {"https://evil.example", "https://localhost:1", "null", "https://localhost.evil"}) {
      WebClient c(port, true);
      EXPECT_FALSE(c.Upgrade("/ws", origin)) << origin;
    }
    EXPECT_EQ(s.Stop().web.connections_refused, 4);
    EXPECT_NE(log.find("its page is from https://evil.example"), std::string::npos) << log;
  }
  o.web.any_origin = true;  // --web-any-origin
  WebServer s(o);
  WebClient c(s.server.web_port(), true);
  EXPECT_TRUE(c.Upgrade("/ws", "https://evil.example"));
}

// --allow holds for the page and the WebSocket (refused from outside); the shared key for each
// message ("key" as in a UDP frame): without it no body comes back.
TEST(WebServe, AllowAndTheSharedKeyHoldForThePageAndTheWebSocket) {
  PageFolder page;
  std::string log;
  ServeOptions o = WebOptionsFor(page, page.dir / "cert", &log);
  o.access.allow = {Cidr::Parse("10.0.0.0/8")};
  {
    WebServer s(o);
    WebClient get(s.server.web_port(), true);
    EXPECT_EQ(get.Get("/index.html").status, 403);
    WebClient ws(s.server.web_port(), true);
    EXPECT_FALSE(ws.Upgrade());
    const ServeStats& st = s.Stop();
    EXPECT_EQ(st.web.http_refused, 1);
    EXPECT_EQ(st.web.connections_refused, 1);
    EXPECT_NE(log.find("refused a WebSocket from 127.0.0.1"), std::string::npos) << log;
  }
  o.access.allow = {Cidr::Parse("127.0.0.0/8")};
  o.access.key = "s3cret";
  WebServer s(o);
  WebClient c(s.server.web_port(), true);
  ASSERT_TRUE(c.Upgrade());
  ASSERT_TRUE(c.SendFrame(Frame(0.0, 0, "quest")));
  EXPECT_EQ(c.ReadText(300).opcode, -1);  // no key: no body
  std::string keyed = Frame(1 / 30.0, 0, "quest");
  keyed.insert(1, "\"key\":\"s3cret\",");
  ASSERT_TRUE(c.SendFrame(keyed));
  EXPECT_EQ(c.ReadText().opcode, 1);
  const ServeStats& st = s.Stop();
  SCOPED_TRACE(log);
  EXPECT_EQ(st.refused_key, 1);
  EXPECT_EQ(st.web_frames, 1);
  EXPECT_EQ(st.poses_sent, 1);
}

TEST(WebServe, ConnectionsRateAndIdleTimeAreBounded) {
  PageFolder page;
  std::string log;
  ServeOptions o = WebOptionsFor(page, page.dir / "cert", &log);
  o.web.max_clients = 2;
  o.web.max_rate = 10;
  o.web.idle_timeout_s = 0.5;
  WebServer s(o);
  const int port = s.server.web_port();
  {
    WebClient a(port, true), b(port, true), third(port, true);
    ASSERT_TRUE(a.Upgrade());
    ASSERT_TRUE(b.Upgrade());
    EXPECT_FALSE(third.Upgrade());  // all 2 places taken
    WebClient wrong(port, true);
    EXPECT_FALSE(wrong.Upgrade("/other"));  // the WebSocket is /ws only
    // 40 messages at once: the bucket holds 10 a second.
    for (int k = 0; k < 40; ++k) ASSERT_TRUE(a.SendFrame(Frame(k / 60.0)));
    int bodies = 0;
    while (a.ReadText(500).opcode == 1) ++bodies;
    EXPECT_LE(bodies, 15);
    // b sends nothing: closed once idle (0.5 s), well before the 3 s the read waits.
    const auto start = WebClient::Clock::now();
    EXPECT_NE(b.ReadText(3000).opcode, 1);
    EXPECT_LT(std::chrono::duration<double>(WebClient::Clock::now() - start).count(), 2.5);
  }
  // A place is free again: a new connection is accepted.
  WebClient again(port, true);
  EXPECT_TRUE(again.Upgrade());
  const ServeStats& st = s.Stop();
  SCOPED_TRACE(log);
  EXPECT_EQ(st.web.connections_refused, 1);
  EXPECT_GE(st.web.rate_limited, 25);
  EXPECT_LE(st.web_frames, 15);
  EXPECT_GE(st.web.idle_closed, 1);
  EXPECT_NE(log.find("all 2 connections are taken"), std::string::npos);
}

}  // namespace
}  // namespace ap::serve
