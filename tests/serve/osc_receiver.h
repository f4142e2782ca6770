// Test helper for serve's tests: a liblo receiver on an ephemeral loopback port that records
// every message (VRChat OSC and VMC outputs).
#pragma once

#include <lo/lo.h>

#include <string>
#include <vector>

namespace ap::serve {

struct Receiver {
  struct Msg {
    std::string path, types, str;
    std::vector<float> f;
  };
  Receiver() {
    server = lo_server_new_with_proto(nullptr, LO_UDP, nullptr);
    lo_server_add_method(server, nullptr, nullptr, &Receiver::Handle, this);
  }
  ~Receiver() { lo_server_free(server); }
  Receiver(const Receiver&) = delete;
  Receiver& operator=(const Receiver&) = delete;
  static int Handle(const char* path, const char* types, lo_arg** argv, int argc, lo_message,
                    void* user) {
    auto* r = static_cast<Receiver*>(user);
    Msg m{path, types, "", {}};
    for (int i = 0; i < argc; ++i) {
      if (types[i] == 's') m.str = &argv[i]->s;
      if (types[i] == 'f') m.f.push_back(argv[i]->f);
    }
    r->got.push_back(m);
    return 0;
  }
  void Drain() {
    while (lo_server_recv_noblock(server, 200) > 0) {
    }
  }
  int port() const { return lo_server_get_port(server); }
  std::string hostport() const { return "127.0.0.1:" + std::to_string(port()); }
  lo_server server;
  std::vector<Msg> got;
};

}  // namespace ap::serve
