// The web bridge's certificate: made, kept and checked with OpenSSL (see web_cert.h).
#include "serve/web_cert.h"

#include <fcntl.h>
#include <openssl/bio.h>
#include <openssl/bn.h>
#include <openssl/err.h>
#include <openssl/evp.h>
#include <openssl/pem.h>
#include <openssl/rand.h>
#include <openssl/x509.h>
#include <openssl/x509v3.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cctype>
#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <memory>

#include "core/atomic_file.h"
#include "core/error.h"

namespace ap::serve {

namespace {

constexpr long kValidDays = 825;  // the longest validity Apple's and Chrome's rules accept

template <class T, void (*F)(T*)>
struct Deleter {
  void operator()(T* p) const { F(p); }
};
using Bio = std::unique_ptr<BIO, Deleter<BIO, BIO_free_all>>;
using Pkey = std::unique_ptr<EVP_PKEY, Deleter<EVP_PKEY, EVP_PKEY_free>>;
using Cert = std::unique_ptr<X509, Deleter<X509, X509_free>>;
using Ext = std::unique_ptr<X509_EXTENSION, Deleter<X509_EXTENSION, X509_EXTENSION_free>>;

// OpenSSL's queued errors as text ("" when none), clearing the queue.
std::string SslErrors() {
  std::string s;
  while (const unsigned long e = ERR_get_error()) {
    char b[256];
    ERR_error_string_n(e, b, sizeof b);
    s += (s.empty() ? "" : "; ") + std::string(b);
  }
  return s;
}

[[noreturn]] void Fail(const std::string& what) {
  const std::string errors = SslErrors();
  throw Error("serve: " + what + (errors.empty() ? "" : " (" + errors + ")"));
}

Cert ReadCert(const std::string& path) {
  const std::string pem = ReadFile(path, "certificate");
  Bio bio(BIO_new_mem_buf(pem.data(), static_cast<int>(pem.size())));
  Cert x(PEM_read_bio_X509(bio.get(), nullptr, nullptr, nullptr));
  if (!x) Fail(path + ": not a PEM certificate");
  return x;
}

Pkey ReadKey(const std::string& path) {
  const std::string pem = ReadFile(path, "private key");
  Bio bio(BIO_new_mem_buf(pem.data(), static_cast<int>(pem.size())));
  Pkey k(PEM_read_bio_PrivateKey(bio.get(), nullptr, nullptr, nullptr));
  if (!k) Fail(path + ": not an unencrypted PEM private key");
  return k;
}

std::string Fingerprint(X509* x) {
  unsigned char md[EVP_MAX_MD_SIZE];
  unsigned int n = 0;
  if (X509_digest(x, EVP_sha256(), md, &n) != 1) Fail("cannot hash the certificate");
  std::string s;
  for (unsigned int i = 0; i < n; ++i) {
    char b[4];
    std::snprintf(b, sizeof b, "%s%02X", i ? ":" : "", md[i]);
    s += b;
  }
  return s;
}

std::string Pem(int (*write)(BIO*, void*), void* object) {
  Bio bio(BIO_new(BIO_s_mem()));
  if (!bio || write(bio.get(), object) != 1) Fail("cannot write PEM");
  char* data = nullptr;
  const long n = BIO_get_mem_data(bio.get(), &data);
  return std::string(data, static_cast<std::size_t>(n));
}

// The machine's hostname when it is a plain DNS name (it goes into the SAN list), else "".
std::string Hostname() {
  char b[256] = {};
  if (gethostname(b, sizeof b - 1) != 0) return "";
  const std::string h = b;
  for (const char c : h)
    if (!std::isalnum(static_cast<unsigned char>(c)) && c != '-' && c != '.') return "";
  return h == "localhost" ? "" : h;
}

void AddExt(X509* x, int nid, const std::string& value) {
  X509V3_CTX ctx;
  X509V3_set_ctx_nodb(&ctx);
  X509V3_set_ctx(&ctx, x, x, nullptr, nullptr, 0);
  Ext ext(X509V3_EXT_conf_nid(nullptr, &ctx, nid, value.c_str()));
  if (!ext || X509_add_ext(x, ext.get(), -1) != 1) Fail("cannot add " + value);
}

void MakePair(const std::string& cert_path, const std::string& key_path) {
  Pkey key(EVP_EC_gen("P-256"));
  if (!key) Fail("cannot make an EC key");
  Cert x(X509_new());
  unsigned char serial[16];
  if (!x || RAND_bytes(serial, sizeof serial) != 1) Fail("cannot make a certificate");
  serial[0] &= 0x7f;  // a positive serial number
  BIGNUM* bn = BN_bin2bn(serial, sizeof serial, nullptr);
  const bool serial_ok = bn && BN_to_ASN1_INTEGER(bn, X509_get_serialNumber(x.get()));
  BN_free(bn);
  if (!serial_ok || X509_set_version(x.get(), 2) != 1 ||
      !X509_gmtime_adj(X509_getm_notBefore(x.get()), -3600) ||
      !X509_gmtime_adj(X509_getm_notAfter(x.get()), kValidDays * 86400L) ||
      X509_set_pubkey(x.get(), key.get()) != 1)
    Fail("cannot make a certificate");
  const std::string host = Hostname();
  const std::string cn = "avatarposer serve" + (host.empty() ? "" : " on " + host);
  X509_NAME* name = X509_get_subject_name(x.get());
  if (X509_NAME_add_entry_by_txt(name, "CN", MBSTRING_ASC,
                                 reinterpret_cast<const unsigned char*>(cn.c_str()), -1, -1,
                                 0) != 1 ||
      X509_set_issuer_name(x.get(), name) != 1)
    Fail("cannot name the certificate");
  AddExt(x.get(), NID_subject_alt_name,
         "DNS:localhost,IP:127.0.0.1" + (host.empty() ? "" : ",DNS:" + host));
  AddExt(x.get(), NID_basic_constraints, "critical,CA:FALSE");
  AddExt(x.get(), NID_key_usage, "critical,digitalSignature");
  AddExt(x.get(), NID_ext_key_usage, "serverAuth");
  if (X509_sign(x.get(), key.get(), EVP_sha256()) <= 0) Fail("cannot sign the certificate");
  // The key file is made 0600 before the atomic write, which keeps an existing file's mode.
  const int fd = ::open(key_path.c_str(), O_WRONLY | O_CREAT | O_CLOEXEC | O_NOFOLLOW, 0600);
  if (fd < 0 || ::fchmod(fd, 0600) != 0) {
    const int e = errno;
    if (fd >= 0) ::close(fd);
    throw Error("serve: " + key_path + ": cannot write the private key: " + std::strerror(e));
  }
  ::close(fd);
  WriteFileAtomic(key_path, Pem(
                                [](BIO* b, void* k) {
                                  return PEM_write_bio_PrivateKey(b, static_cast<EVP_PKEY*>(k),
                                                                  nullptr, nullptr, 0, nullptr,
                                                                  nullptr);
                                },
                                key.get()));
  WriteFileAtomic(
      cert_path,
      Pem([](BIO* b, void* c) { return PEM_write_bio_X509(b, static_cast<X509*>(c)); }, x.get()));
}

}  // namespace

std::string DefaultCertDir() {
  if (const char* x = std::getenv("XDG_CONFIG_HOME"); x && *x == '/')
    return std::string(x) + "/avatarposer";
  const char* home = std::getenv("HOME");
  if (!home || !*home)
    throw Error(
        "serve: neither XDG_CONFIG_HOME nor HOME is set: name a certificate with --cert "
        "and --key");
  return std::string(home) + "/.config/avatarposer";
}

TlsFiles GivenCert(const std::string& cert, const std::string& key) {
  Cert x = ReadCert(cert);
  Pkey k = ReadKey(key);
  if (X509_check_private_key(x.get(), k.get()) != 1)
    Fail(key + " is not the private key of " + cert);
  if (X509_cmp_current_time(X509_get0_notAfter(x.get())) <= 0)
    throw Error("serve: " + cert + " has expired");
  TlsFiles f;
  f.cert = cert;
  f.key = key;
  f.fingerprint = Fingerprint(x.get());
  return f;
}

TlsFiles SelfSignedCert(const std::string& dir) {
  std::error_code ec;
  const std::filesystem::path parent = std::filesystem::path(dir).parent_path();
  if (!parent.empty()) std::filesystem::create_directories(parent, ec);
  if ((::mkdir(dir.c_str(), 0700) != 0 && errno != EEXIST) || !std::filesystem::is_directory(dir))
    throw Error("serve: cannot make the folder " + dir +
                " for the web certificate: " + std::strerror(errno));
  const std::string cert = dir + "/web-cert.pem", key = dir + "/web-key.pem";
  std::string note;
  if (!std::filesystem::exists(cert) || !std::filesystem::exists(key)) {
    note = "no certificate yet";
  } else if (X509_cmp_current_time(X509_get0_notAfter(ReadCert(cert).get())) <= 0) {
    note = "the previous one expired";
  }
  if (!note.empty()) MakePair(cert, key);
  TlsFiles f;
  try {
    f = GivenCert(cert, key);
  } catch (const Error& e) {
    throw Error(std::string(e.what()) + " (delete " + cert + " and " + key +
                " to make a new pair)");
  }
  f.made = !note.empty();
  f.note = note;
  return f;
}

}  // namespace ap::serve
