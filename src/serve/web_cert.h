// The web bridge's TLS certificate (`serve --web`): WebXR needs a secure context, so the page and
// its WebSocket are served over HTTPS. By default serve makes a self-signed certificate (EC P-256,
// SAN localhost, 127.0.0.1 and the machine's hostname) with OpenSSL on the first start, keeps it
// (the key file mode 0600, both written atomically) and reuses it, so the headset's browser is
// asked to accept it once; its SHA-256 fingerprint is logged for checking it there.
#pragma once

#include <string>

namespace ap::serve {

struct TlsFiles {
  std::string cert, key;    // PEM files
  std::string fingerprint;  // SHA-256 of the certificate (DER), "AB:CD:..." as browsers show it
  bool made = false;        // true when this call made the pair
  std::string note;         // why a new pair was made ("" when reused or given)
};

// Where the self-signed pair is kept: $XDG_CONFIG_HOME/avatarposer, else ~/.config/avatarposer.
std::string DefaultCertDir();

// The pair web-cert.pem / web-key.pem in `dir` (made, with the folder, when missing or expired).
// Throws ap::Error when the files are there but unusable, naming them.
TlsFiles SelfSignedCert(const std::string& dir);

// A given pair (--cert, --key): both readable, PEM, the key the certificate's. Throws ap::Error.
TlsFiles GivenCert(const std::string& cert, const std::string& key);

}  // namespace ap::serve
