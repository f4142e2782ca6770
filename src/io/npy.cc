// .npy / .npz reading and writing; see npy.h.
#include "io/npy.h"

#include <unistd.h>
#include <zip.h>

#include <algorithm>
#include <atomic>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <limits>
#include <memory>
#include <sstream>

#include "core/atomic_file.h"
#include "core/error.h"
#include "core/input_limits.h"

namespace ap {
namespace {

constexpr char kMagic[] = "\x93NUMPY";
constexpr std::size_t kMagicLen = 6;
constexpr std::size_t kArrayAlign = 64;
constexpr std::size_t kGrowthAxisMaxDigits = 21;  // numpy's spare room for a growing shape
constexpr std::uint64_t kMaxDim = std::uint64_t(1) << 60;
constexpr std::size_t kMaxStringItem = std::size_t(1) << 30;  // bytes per string element

[[noreturn]] void Fail(const std::string& where, const std::string& what) {
  throw Error(where + ": " + what);
}

bool MulOverflows(std::size_t a, std::size_t b, std::size_t* out) {
  if (a != 0 && b > std::numeric_limits<std::size_t>::max() / a) return true;
  *out = a * b;
  return false;
}

std::uint64_t LoadLE(const std::uint8_t* p, std::size_t n) {
  std::uint64_t v = 0;
  for (std::size_t i = 0; i < n; ++i) v |= std::uint64_t(p[i]) << (8 * i);
  return v;
}

void StoreLE(std::uint64_t v, std::size_t n, std::uint8_t* p) {
  for (std::size_t i = 0; i < n; ++i) p[i] = static_cast<std::uint8_t>((v >> (8 * i)) & 0xffu);
}

template <typename To, typename From>
To BitCast(From from) {
  static_assert(sizeof(To) == sizeof(From), "size mismatch");
  To to;
  std::memcpy(&to, &from, sizeof(To));
  return to;
}

void AppendUtf8(std::uint32_t cp, std::string* out) {
  if (cp > 0x10ffff || (cp >= 0xd800 && cp <= 0xdfff)) cp = 0xfffd;
  if (cp < 0x80) {
    out->push_back(static_cast<char>(cp));
  } else if (cp < 0x800) {
    out->push_back(static_cast<char>(0xc0 | (cp >> 6)));
    out->push_back(static_cast<char>(0x80 | (cp & 0x3f)));
  } else if (cp < 0x10000) {
    out->push_back(static_cast<char>(0xe0 | (cp >> 12)));
    out->push_back(static_cast<char>(0x80 | ((cp >> 6) & 0x3f)));
    out->push_back(static_cast<char>(0x80 | (cp & 0x3f)));
  } else {
    out->push_back(static_cast<char>(0xf0 | (cp >> 18)));
    out->push_back(static_cast<char>(0x80 | ((cp >> 12) & 0x3f)));
    out->push_back(static_cast<char>(0x80 | ((cp >> 6) & 0x3f)));
    out->push_back(static_cast<char>(0x80 | (cp & 0x3f)));
  }
}

// Lenient UTF-8 decoder: malformed sequences become U+FFFD.
std::vector<std::uint32_t> DecodeUtf8(const std::string& s) {
  std::vector<std::uint32_t> cps;
  std::size_t i = 0;
  while (i < s.size()) {
    const auto c = static_cast<unsigned char>(s[i]);
    std::size_t len = 0;
    std::uint32_t cp = 0;
    if (c < 0x80) {
      len = 1;
      cp = c;
    } else if ((c & 0xe0) == 0xc0) {
      len = 2;
      cp = c & 0x1fu;
    } else if ((c & 0xf0) == 0xe0) {
      len = 3;
      cp = c & 0x0fu;
    } else if ((c & 0xf8) == 0xf0) {
      len = 4;
      cp = c & 0x07u;
    }
    bool ok = len > 0 && i + len <= s.size();
    for (std::size_t k = 1; ok && k < len; ++k) {
      const auto cc = static_cast<unsigned char>(s[i + k]);
      if ((cc & 0xc0) != 0x80) ok = false;
      cp = (cp << 6) | (cc & 0x3fu);
    }
    if (!ok) {
      cps.push_back(0xfffd);
      ++i;
      continue;
    }
    cps.push_back(cp);
    i += len;
  }
  return cps;
}

std::size_t ByteWidth(NpyType t) {
  switch (t) {
    case NpyType::kBool:
    case NpyType::kInt8:
    case NpyType::kUInt8:
    case NpyType::kBytes:
      return 1;
    case NpyType::kInt16:
    case NpyType::kUInt16:
      return 2;
    case NpyType::kInt32:
    case NpyType::kUInt32:
    case NpyType::kFloat32:
    case NpyType::kUnicode:
      return 4;
    case NpyType::kInt64:
    case NpyType::kUInt64:
    case NpyType::kFloat64:
      return 8;
  }
  return 1;
}

double ElementToDouble(NpyType t, const std::uint8_t* p) {
  switch (t) {
    case NpyType::kBool:
      return p[0] != 0 ? 1.0 : 0.0;
    case NpyType::kInt8:
      return static_cast<double>(BitCast<std::int8_t>(p[0]));
    case NpyType::kUInt8:
      return static_cast<double>(p[0]);
    case NpyType::kInt16:
      return static_cast<double>(BitCast<std::int16_t>(static_cast<std::uint16_t>(LoadLE(p, 2))));
    case NpyType::kUInt16:
      return static_cast<double>(LoadLE(p, 2));
    case NpyType::kInt32:
      return static_cast<double>(BitCast<std::int32_t>(static_cast<std::uint32_t>(LoadLE(p, 4))));
    case NpyType::kUInt32:
      return static_cast<double>(LoadLE(p, 4));
    case NpyType::kInt64:
      return static_cast<double>(BitCast<std::int64_t>(LoadLE(p, 8)));
    case NpyType::kUInt64:
      return static_cast<double>(LoadLE(p, 8));
    case NpyType::kFloat32:
      return static_cast<double>(BitCast<float>(static_cast<std::uint32_t>(LoadLE(p, 4))));
    case NpyType::kFloat64:
      return BitCast<double>(LoadLE(p, 8));
    case NpyType::kUnicode:
    case NpyType::kBytes:
      break;
  }
  return 0.0;
}

std::string OriginOr(const NpyArray& a) { return a.origin.empty() ? "npy array" : a.origin; }

// Storage-order elements -> C order.
template <typename T>
std::vector<T> ToCOrder(const NpyArray& a, std::vector<T> stored) {
  if (!a.fortran_order || a.shape.size() < 2 || stored.empty()) return stored;
  const std::size_t nd = a.shape.size();
  std::vector<std::size_t> cstride(nd, 1);
  for (std::size_t k = nd - 1; k-- > 0;) cstride[k] = cstride[k + 1] * a.shape[k + 1];
  std::vector<std::size_t> idx(nd, 0);
  std::vector<T> out(stored.size());
  std::size_t c = 0;
  for (std::size_t f = 0; f < stored.size(); ++f) {
    out[c] = std::move(stored[f]);
    // Advance the Fortran-order counter (axis 0 fastest) and keep the C offset in step.
    for (std::size_t k = 0; k < nd; ++k) {
      ++idx[k];
      c += cstride[k];
      if (idx[k] < a.shape[k]) break;
      c -= idx[k] * cstride[k];
      idx[k] = 0;
    }
  }
  return out;
}

// ---- header parsing ----

class HeaderParser {
 public:
  HeaderParser(const char* begin, const char* end, const std::string& where)
      : p_(begin), end_(end), where_(where) {}

  void SkipSpace() {
    while (p_ < end_ && (*p_ == ' ' || *p_ == '\t' || *p_ == '\n' || *p_ == '\r')) ++p_;
  }
  bool AtEnd() {
    SkipSpace();
    return p_ >= end_;
  }
  char Peek() {
    SkipSpace();
    return p_ < end_ ? *p_ : '\0';
  }
  void Expect(char c, const char* what) {
    if (Peek() != c) Bad(std::string("expected '") + c + "' " + what);
    ++p_;
  }
  bool Accept(char c) {
    if (Peek() != c) return false;
    ++p_;
    return true;
  }
  std::string String() {
    const char q = Peek();
    if (q != '\'' && q != '"') Bad("expected a quoted string");
    ++p_;
    std::string s;
    while (p_ < end_ && *p_ != q) {
      if (*p_ == '\\' && p_ + 1 < end_) ++p_;
      s.push_back(*p_++);
    }
    if (p_ >= end_) Bad("unterminated string");
    ++p_;
    return s;
  }
  bool Bool() {
    SkipSpace();
    if (Word("True")) return true;
    if (Word("False")) return false;
    Bad("fortran_order must be True or False");
  }
  std::vector<std::size_t> Shape() {
    if (Peek() == '[') Bad("shape must be a tuple");
    Expect('(', "to open the shape tuple");
    std::vector<std::size_t> shape;
    while (!Accept(')')) {
      SkipSpace();
      if (p_ >= end_ || *p_ < '0' || *p_ > '9') Bad("shape must hold non-negative integers");
      std::uint64_t v = 0;
      while (p_ < end_ && *p_ >= '0' && *p_ <= '9') {
        v = v * 10 + static_cast<std::uint64_t>(*p_ - '0');
        if (v > kMaxDim) Bad("shape dimension too large");
        ++p_;
      }
      if (p_ < end_ && (*p_ == 'L' || *p_ == 'l')) ++p_;  // Python 2 long
      shape.push_back(static_cast<std::size_t>(v));
      if (shape.size() > 64) Bad("more than 64 dimensions");
      if (!Accept(',')) {
        Expect(')', "to close the shape tuple");
        break;
      }
    }
    return shape;
  }
  [[noreturn]] void Bad(const std::string& what) { Fail(where_, "malformed .npy header: " + what); }

 private:
  bool Word(const char* w) {
    const std::size_t n = std::strlen(w);
    if (static_cast<std::size_t>(end_ - p_) >= n && std::memcmp(p_, w, n) == 0) {
      p_ += n;
      return true;
    }
    return false;
  }
  const char* p_;
  const char* end_;
  const std::string& where_;
};

[[noreturn]] void UnsupportedDtype(const std::string& where, const std::string& descr,
                                   const std::string& why) {
  Fail(where, "unsupported dtype '" + descr + "'" + (why.empty() ? "" : ": " + why));
}

void ParseDescr(const std::string& descr, const std::string& where, NpyArray* a) {
  auto unsupported = [&](const std::string& why) { UnsupportedDtype(where, descr, why); };
  std::size_t i = 0;
  char order = '=';
  if (!descr.empty() && std::strchr("<>|=", descr[0]) != nullptr) order = descr[i++];
  if (i >= descr.size()) unsupported("");
  const char kind = descr[i++];
  std::size_t n = 0;
  bool has_n = false;
  for (; i < descr.size(); ++i) {
    if (descr[i] < '0' || descr[i] > '9') unsupported("");
    n = n * 10 + static_cast<std::size_t>(descr[i] - '0');
    if (n > kMaxStringItem) unsupported("element too large");
    has_n = true;
  }
  switch (kind) {
    case '?':
      if (has_n && n != 1) unsupported("");
      a->type = NpyType::kBool;
      break;
    case 'b':
      if (n != 1) unsupported("");
      a->type = NpyType::kBool;
      break;
    case 'i':
    case 'u': {
      const bool s = kind == 'i';
      if (n == 1)
        a->type = s ? NpyType::kInt8 : NpyType::kUInt8;
      else if (n == 2)
        a->type = s ? NpyType::kInt16 : NpyType::kUInt16;
      else if (n == 4)
        a->type = s ? NpyType::kInt32 : NpyType::kUInt32;
      else if (n == 8)
        a->type = s ? NpyType::kInt64 : NpyType::kUInt64;
      else
        unsupported("");
      break;
    }
    case 'f':
      if (n == 4)
        a->type = NpyType::kFloat32;
      else if (n == 8)
        a->type = NpyType::kFloat64;
      else
        unsupported("only 4- and 8-byte floats are read");
      break;
    case 'U':
      if (!has_n) unsupported("");
      a->type = NpyType::kUnicode;
      break;
    case 'S':
    case 'a':
      if (!has_n) unsupported("");
      a->type = NpyType::kBytes;
      break;
    case 'O':
      Fail(where,
           "object arrays ('" + descr + "', Python pickles) are not supported; save plain arrays");
    case 'V':
      UnsupportedDtype(where, descr, "structured/void arrays are not supported");
    case 'c':
      UnsupportedDtype(where, descr, "complex numbers are not supported");
    case 'M':
    case 'm':
      UnsupportedDtype(where, descr, "datetimes are not supported");
    default:
      UnsupportedDtype(where, descr, "");
  }
  // Zero-width strings ('|S0', '<U0') hold nothing, and would let a shape of 1e9 elements
  // pass the data-size check (found by fuzz_npy): NumPy itself never writes them (b"" is
  // '|S1').
  if ((a->type == NpyType::kUnicode || a->type == NpyType::kBytes) && n == 0)
    unsupported("zero-width strings are not supported");
  a->itemsize = a->type == NpyType::kUnicode ? 4 * n
                : a->type == NpyType::kBytes ? n
                                             : ByteWidth(a->type);
  if (order == '>' && ByteWidth(a->type) > 1)
    Fail(where, "big-endian dtype '" + descr +
                    "' is not supported; save the array little-endian (astype('<...'))");
}

// Python's repr of a tuple of ints.
std::string ShapeRepr(const std::vector<std::size_t>& shape) {
  std::string s = "(";
  for (std::size_t i = 0; i < shape.size(); ++i) {
    if (i) s += ", ";
    s += std::to_string(shape[i]);
  }
  if (shape.size() == 1) s += ",";
  return s + ")";
}

std::string TempPathFor(const std::string& path) {
  static std::atomic<unsigned> counter{0};
  return path + ".tmp" + std::to_string(static_cast<long>(getpid())) + "_" +
         std::to_string(counter++);
}

// ---- .npy header ----

// Where an .npy's header dict and its data begin.
struct NpyPrefix {
  std::size_t dict_begin = 0, data_begin = 0;
};

// The magic, version and header length of an .npy of `size` bytes; `bytes` holds at least its
// first min(size, 12).
NpyPrefix ParsePrefix(const std::uint8_t* bytes, std::size_t size, const std::string& where) {
  if (size < kMagicLen || std::memcmp(bytes, kMagic, kMagicLen) != 0) {
    if (size >= 2 && bytes[0] == 'P' && bytes[1] == 'K')
      Fail(where, "bad magic: this is a zip (.npz) file, not a .npy file");
    Fail(where, size < kMagicLen ? "truncated: too short for the .npy magic"
                                 : "bad magic: not a .npy file (expected \\x93NUMPY)");
  }
  if (size < 10) Fail(where, "truncated header: " + std::to_string(size) + " bytes");
  const unsigned major = bytes[6], minor = bytes[7];
  std::size_t header_len = 0, start = 0;
  if (major == 1) {
    header_len = static_cast<std::size_t>(LoadLE(bytes + 8, 2));
    start = 10;
  } else if (major == 2 || major == 3) {
    if (size < 12) Fail(where, "truncated header: " + std::to_string(size) + " bytes");
    header_len = static_cast<std::size_t>(LoadLE(bytes + 8, 4));
    start = 12;
  } else {
    Fail(where,
         "unsupported .npy format version " + std::to_string(major) + "." + std::to_string(minor));
  }
  if (header_len > size - start)
    Fail(where, "truncated header: it claims " + std::to_string(header_len) + " bytes, " +
                    std::to_string(size - start) + " present");
  return {start, start + header_len};
}

// The array the header dict describes (dtype, order, shape; no data); `bytes` holds the .npy
// up to pre.data_begin.
NpyArray ParseHeaderDict(const std::uint8_t* bytes, const NpyPrefix& pre,
                         const std::string& where) {
  const char* h = reinterpret_cast<const char*>(bytes + pre.dict_begin);
  HeaderParser p(h, h + (pre.data_begin - pre.dict_begin), where);
  NpyArray a;
  bool have_descr = false, have_order = false, have_shape = false;
  std::string descr;
  p.Expect('{', "at the start of the header dict");
  while (!p.Accept('}')) {
    const std::string key = p.String();
    p.Expect(':', "after a key");
    if (key == "descr") {
      if (p.Peek() == '[' || p.Peek() == '{')
        Fail(where, "unsupported dtype: structured arrays are not supported");
      descr = p.String();
      have_descr = true;
    } else if (key == "fortran_order") {
      a.fortran_order = p.Bool();
      have_order = true;
    } else if (key == "shape") {
      a.shape = p.Shape();
      have_shape = true;
    } else {
      p.Bad("unexpected key '" + key + "'");
    }
    if (!p.Accept(',')) {
      p.Expect('}', "to close the header dict");
      break;
    }
  }
  if (!p.AtEnd()) p.Bad("text after the header dict");
  if (!have_descr || !have_order || !have_shape)
    p.Bad(std::string("missing key '") +
          (!have_descr   ? "descr"
           : !have_order ? "fortran_order"
                         : "shape") +
          "'");
  ParseDescr(descr, where, &a);

  a.origin = where;
  return a;
}

// The data bytes the header's shape and dtype need (overflow-safe), checked against the `have`
// bytes after the header.
std::size_t DataBytes(const NpyArray& a, std::size_t have, const std::string& where) {
  std::size_t count = 1;
  for (std::size_t d : a.shape)
    if (MulOverflows(count, d, &count)) Fail(where, "shape " + a.shape_string() + " is too large");
  std::size_t nbytes = 0;
  if (MulOverflows(count, a.itemsize, &nbytes))
    Fail(where, "shape " + a.shape_string() + " is too large");
  if (nbytes > have)
    Fail(where, "data shorter than the shape says: shape " + a.shape_string() + " of '" +
                    a.descr() + "' needs " + std::to_string(nbytes) + " bytes, the file has " +
                    std::to_string(have));
  return nbytes;
}

// ---- zip helpers ----

struct ZipDiscard {
  void operator()(zip_t* z) const {
    if (z) zip_discard(z);
  }
};
using ZipPtr = std::unique_ptr<zip_t, ZipDiscard>;

std::string ZipErrorString(int code) {
  zip_error_t e;
  zip_error_init_with_code(&e, code);
  std::string s = zip_error_strerror(&e);
  zip_error_fini(&e);
  return s;
}

ZipPtr OpenZipFile(const std::string& path) {
  int code = 0;
  zip_t* z = zip_open(path.c_str(), ZIP_RDONLY, &code);
  if (!z) {
    if (code == ZIP_ER_NOZIP || code == ZIP_ER_INCONS)
      Fail(path, "not an .npz (zip) file: " + ZipErrorString(code));
    Fail(path, "cannot open .npz: " + ZipErrorString(code));
  }
  return ZipPtr(z);
}

ZipPtr OpenZipBuffer(const void* bytes, std::size_t size, const std::string& where) {
  zip_error_t err;
  zip_error_init(&err);
  static const char kEmpty = 0;
  zip_source_t* src = zip_source_buffer_create(size ? bytes : &kEmpty, size, 0, &err);
  if (!src) {
    const std::string s = zip_error_strerror(&err);
    zip_error_fini(&err);
    Fail(where, "cannot read .npz buffer: " + s);
  }
  zip_t* z = zip_open_from_source(src, ZIP_RDONLY, &err);
  if (!z) {
    zip_source_free(src);
    const std::string s = zip_error_strerror(&err);
    zip_error_fini(&err);
    Fail(where, "not an .npz (zip) file: " + s);
  }
  zip_error_fini(&err);
  return ZipPtr(z);
}

// Deflate's densest output: 258 bytes from 2 bits. A zip directory claiming more from a
// member's compressed bytes is corrupt (or a bomb) and is refused before inflating.
constexpr std::uint64_t kDeflateMaxRatio = 1032;

// Reads up to n bytes of a member; fewer only at its end.
std::size_t ReadUpTo(zip_file_t* f, void* out, std::size_t n, const std::string& where) {
  std::size_t got = 0;
  while (got < n) {
    const zip_int64_t r = zip_fread(f, static_cast<char*>(out) + got, n - got);
    if (r < 0)
      Fail(where,
           std::string("cannot read member (corrupt or truncated zip): ") + zip_file_strerror(f));
    if (r == 0) break;
    got += static_cast<std::size_t>(r);
  }
  return got;
}

struct ZipFileClose {
  void operator()(zip_file_t* f) const { zip_fclose(f); }
};
using ZipFilePtr = std::unique_ptr<zip_file_t, ZipFileClose>;

}  // namespace

// ---- NpzReader ----

struct NpzReader::Member {
  zip_uint64_t index = 0;
  std::string where;       // "file.npz:poses.npy"
  std::uint64_t size = 0;  // inflated, as the zip directory states
  std::size_t data_begin = 0, data_bytes = 0;
  NpyArray header;  // without data
};

struct NpzReader::Zip {
  ZipPtr z;
};

NpzReader::NpzReader(const std::string& path, std::size_t max_bytes)
    : where_(path), max_bytes_(max_bytes), zip_(new Zip{OpenZipFile(path)}) {
  List();
}

NpzReader::NpzReader(const void* bytes, std::size_t size, const std::string& where,
                     std::size_t max_bytes)
    : where_(where), max_bytes_(max_bytes), zip_(new Zip{OpenZipBuffer(bytes, size, where)}) {
  List();
}

NpzReader::~NpzReader() = default;

void NpzReader::List() {
  const zip_int64_t n = zip_get_num_entries(zip_->z.get(), 0);
  for (zip_int64_t i = 0; i < n; ++i) {
    const char* cname = zip_get_name(zip_->z.get(), static_cast<zip_uint64_t>(i), 0);
    if (!cname) continue;
    const std::string name = cname;
    if (name.size() < 4 || name.compare(name.size() - 4, 4, ".npy") != 0) continue;
    const std::string key = name.substr(0, name.size() - 4);
    if (index_.count(key)) Fail(where_ + ":" + name, "duplicate member");
    index_[key] = static_cast<zip_uint64_t>(i);
    names_.push_back(key);
  }
}

const NpyArray* NpzReader::Header(const std::string& name) {
  if (auto it = headers_.find(name); it != headers_.end()) return &it->second->header;
  const auto idx = index_.find(name);
  if (idx == index_.end()) return nullptr;
  zip_t* z = zip_->z.get();
  auto m = std::make_unique<Member>();
  m->index = idx->second;
  m->where = where_ + ":" + name + ".npy";
  zip_stat_t st;
  zip_stat_init(&st);
  if (zip_stat_index(z, m->index, 0, &st) != 0)
    Fail(m->where, std::string("cannot stat member: ") + zip_strerror(z));
  if (!(st.valid & ZIP_STAT_SIZE) || !(st.valid & ZIP_STAT_COMP_SIZE) ||
      !(st.valid & ZIP_STAT_COMP_METHOD))
    Fail(m->where, "the zip directory does not state the member's sizes");
  // The stated sizes, checked before anything is inflated.
  CheckInputSize(m->where, "the member inflates to", st.size, max_bytes_);
  if (st.comp_method == ZIP_CM_STORE && st.size != st.comp_size)
    Fail(m->where, "corrupt zip: a stored member of " + std::to_string(st.comp_size) +
                       " bytes said to hold " + std::to_string(st.size));
  if (st.comp_method == ZIP_CM_DEFLATE && st.size / kDeflateMaxRatio > st.comp_size)
    Fail(m->where, "corrupt zip: " + std::to_string(st.comp_size) +
                       " deflated bytes cannot inflate to the " + std::to_string(st.size) +
                       " bytes the zip directory states");
  m->size = st.size;
  ZipFilePtr f(zip_fopen_index(z, m->index, 0));
  if (!f) Fail(m->where, std::string("cannot open member: ") + zip_strerror(z));
  // The .npy header: its prefix, then the dict (within the member's stated size).
  std::vector<std::uint8_t> head(static_cast<std::size_t>(std::min<std::uint64_t>(st.size, 12)));
  if (ReadUpTo(f.get(), head.data(), head.size(), m->where) != head.size())
    Fail(m->where, "corrupt zip: the member inflates to fewer bytes than stated");
  const NpyPrefix pre = ParsePrefix(head.data(), static_cast<std::size_t>(st.size), m->where);
  const std::size_t have = head.size();
  head.resize(pre.data_begin);  // a header shorter than 12 bytes: already read
  if (head.size() > have &&
      ReadUpTo(f.get(), head.data() + have, head.size() - have, m->where) != head.size() - have)
    Fail(m->where, "corrupt zip: the member inflates to fewer bytes than stated");
  m->header = ParseHeaderDict(head.data(), pre, m->where);
  m->header.origin = where_ + ":" + name;
  m->data_begin = pre.data_begin;
  m->data_bytes =
      DataBytes(m->header, static_cast<std::size_t>(st.size) - pre.data_begin, m->where);
  return &headers_.emplace(name, std::move(m)).first->second->header;
}

NpyArray NpzReader::Read(const std::string& name) {
  if (!Header(name)) Fail(where_, "no member '" + name + ".npy'");
  const Member& m = *headers_.at(name);
  CheckInputSize(where_, "the members read inflate to", read_bytes_ + m.size, max_bytes_);
  read_bytes_ += m.size;
  ZipFilePtr f(zip_fopen_index(zip_->z.get(), m.index, 0));
  if (!f) Fail(m.where, std::string("cannot open member: ") + zip_strerror(zip_->z.get()));
  NpyArray a = m.header;
  constexpr std::size_t kChunk = 1 << 16;
  std::vector<std::uint8_t> scratch(kChunk);
  auto skip = [&](std::size_t n) {  // reads n bytes into the scratch buffer, returns how many
    std::size_t got = 0;
    while (got < n) {
      const std::size_t r = ReadUpTo(f.get(), scratch.data(), std::min(kChunk, n - got), m.where);
      if (r == 0) break;
      got += r;
    }
    return got;
  };
  a.data.resize(m.data_bytes);
  if (skip(m.data_begin) != m.data_begin ||
      ReadUpTo(f.get(), a.data.data(), a.data.size(), m.where) != a.data.size())
    Fail(m.where, "corrupt zip: the member inflates to fewer bytes than stated");
  // The rest (ignored, as after a .npy's data) is read to its end, which checks the CRC, but
  // never beyond the size the directory states.
  const std::uint64_t rest = m.size - m.data_begin - m.data_bytes;
  if (skip(static_cast<std::size_t>(rest)) != rest || skip(1) != 0)
    Fail(m.where, "corrupt zip: the member does not inflate to the " + std::to_string(m.size) +
                      " bytes stated");
  const int rc = zip_fclose(f.release());
  if (rc != 0) Fail(m.where, "cannot read member: " + ZipErrorString(rc));
  return a;
}

NpzArchive NpzReader::ReadAll(const std::vector<std::string>* wanted) {
  std::vector<std::string> keys;
  for (const std::string& k : names_)
    if (!wanted || std::find(wanted->begin(), wanted->end(), k) != wanted->end()) keys.push_back(k);
  // Every header first: a member that cannot be read is refused before any is inflated.
  std::uint64_t total = 0;
  for (const std::string& k : keys) {
    Header(k);
    total += headers_.at(k)->size;
    CheckInputSize(where_, "the members read inflate to", total, max_bytes_);
  }
  NpzArchive out;
  for (const std::string& k : keys) out.emplace(k, Read(k));
  return out;
}

// ---- NpyArray ----

std::size_t NpyArray::size() const {
  std::size_t n = 1;
  for (std::size_t d : shape) n *= d;
  return n;
}

std::string NpyArray::descr() const {
  switch (type) {
    case NpyType::kBool:
      return "|b1";
    case NpyType::kInt8:
      return "|i1";
    case NpyType::kUInt8:
      return "|u1";
    case NpyType::kInt16:
      return "<i2";
    case NpyType::kUInt16:
      return "<u2";
    case NpyType::kInt32:
      return "<i4";
    case NpyType::kUInt32:
      return "<u4";
    case NpyType::kInt64:
      return "<i8";
    case NpyType::kUInt64:
      return "<u8";
    case NpyType::kFloat32:
      return "<f4";
    case NpyType::kFloat64:
      return "<f8";
    case NpyType::kUnicode:
      return "<U" + std::to_string(itemsize / 4);
    case NpyType::kBytes:
      return "|S" + std::to_string(itemsize);
  }
  return "?";
}

std::string NpyArray::shape_string() const { return ShapeRepr(shape); }

std::vector<double> NpyArray::ToDoubles() const {
  if (is_string())
    Fail(OriginOr(*this), "expected numbers, found strings (dtype '" + descr() + "')");
  const std::size_t n = size();
  if (data.size() < n * itemsize)
    Fail(OriginOr(*this), "data shorter than the shape " + shape_string() + " says");
  std::vector<double> v(n);
  for (std::size_t i = 0; i < n; ++i) v[i] = ElementToDouble(type, data.data() + i * itemsize);
  return ToCOrder(*this, std::move(v));
}

double NpyArray::ToScalar() const {
  if (size() != 1) Fail(OriginOr(*this), "expected a single value, found shape " + shape_string());
  return ToDoubles()[0];
}

std::vector<std::string> NpyArray::ToStrings() const {
  if (!is_string())
    Fail(OriginOr(*this), "expected strings, found numbers (dtype '" + descr() + "')");
  const std::size_t n = size();
  if (data.size() < n * itemsize)
    Fail(OriginOr(*this), "data shorter than the shape " + shape_string() + " says");
  std::vector<std::string> v(n);
  for (std::size_t i = 0; i < n; ++i) {
    const std::uint8_t* p = data.data() + i * itemsize;
    if (type == NpyType::kBytes) {
      std::size_t len = itemsize;
      while (len > 0 && p[len - 1] == 0) --len;
      v[i].assign(reinterpret_cast<const char*>(p), len);
    } else {
      std::size_t units = itemsize / 4;
      while (units > 0 && LoadLE(p + 4 * (units - 1), 4) == 0) --units;
      for (std::size_t k = 0; k < units; ++k)
        AppendUtf8(static_cast<std::uint32_t>(LoadLE(p + 4 * k, 4)), &v[i]);
    }
  }
  return ToCOrder(*this, std::move(v));
}

std::string NpyArray::ToString() const {
  if (size() != 1) Fail(OriginOr(*this), "expected a single string, found shape " + shape_string());
  return ToStrings()[0];
}

namespace {
void CheckCount(const std::vector<std::size_t>& shape, std::size_t count) {
  std::size_t n = 1;
  for (std::size_t d : shape)
    if (MulOverflows(n, d, &n)) throw Error("NpyArray: shape too large");
  if (n != count)
    throw Error("NpyArray: shape " + ShapeRepr(shape) + " holds " + std::to_string(n) +
                " values, " + std::to_string(count) + " given");
}

template <typename T>
NpyArray FromValues(NpyType type, std::vector<std::size_t> shape, const std::vector<T>& values) {
  CheckCount(shape, values.size());
  NpyArray a;
  a.type = type;
  a.itemsize = sizeof(T);
  a.shape = std::move(shape);
  a.data.resize(values.size() * sizeof(T));
  for (std::size_t i = 0; i < values.size(); ++i) {
    std::uint64_t bits = 0;
    if constexpr (sizeof(T) == 8)
      bits = BitCast<std::uint64_t>(values[i]);
    else
      bits = BitCast<std::uint32_t>(values[i]);
    StoreLE(bits, sizeof(T), a.data.data() + i * sizeof(T));
  }
  return a;
}
}  // namespace

NpyArray NpyArray::FromDoubles(std::vector<std::size_t> shape, const std::vector<double>& values) {
  return FromValues(NpyType::kFloat64, std::move(shape), values);
}
NpyArray NpyArray::FromFloats(std::vector<std::size_t> shape, const std::vector<float>& values) {
  return FromValues(NpyType::kFloat32, std::move(shape), values);
}
NpyArray NpyArray::FromInt64(std::vector<std::size_t> shape,
                             const std::vector<std::int64_t>& values) {
  return FromValues(NpyType::kInt64, std::move(shape), values);
}
NpyArray NpyArray::FromInt32(std::vector<std::size_t> shape,
                             const std::vector<std::int32_t>& values) {
  return FromValues(NpyType::kInt32, std::move(shape), values);
}

NpyArray NpyArray::FromUnicode(const std::string& utf8) {
  const std::vector<std::uint32_t> cps = DecodeUtf8(utf8);
  NpyArray a;
  a.type = NpyType::kUnicode;
  a.itemsize = 4 * std::max<std::size_t>(cps.size(), 1);  // np.array("") is '<U1'
  a.data.assign(a.itemsize, 0);
  for (std::size_t i = 0; i < cps.size(); ++i) StoreLE(cps[i], 4, a.data.data() + 4 * i);
  return a;
}

NpyArray NpyArray::FromBytes(const std::string& bytes) {
  NpyArray a;
  a.type = NpyType::kBytes;
  a.itemsize = std::max<std::size_t>(bytes.size(), 1);  // np.array(b"") is '|S1'
  a.data.assign(a.itemsize, 0);
  std::memcpy(a.data.data(), bytes.data(), bytes.size());
  return a;
}

// ---- .npy ----

NpyArray ParseNpy(const void* bytes_in, std::size_t size, const std::string& where) {
  const auto* bytes = static_cast<const std::uint8_t*>(bytes_in);
  const NpyPrefix pre = ParsePrefix(bytes, size, where);
  NpyArray a = ParseHeaderDict(bytes, pre, where);
  const std::size_t nbytes = DataBytes(a, size - pre.data_begin, where);
  const std::uint8_t* d = bytes + pre.data_begin;
  a.data.assign(d, d + nbytes);
  return a;
}

NpyArray ReadNpy(const std::string& path) {
  CheckFileSize(path);
  std::ifstream in(path, std::ios::binary);
  if (!in) Fail(path, std::string("cannot open: ") + std::strerror(errno));
  std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  if (in.bad()) Fail(path, "read error");
  return ParseNpy(bytes.data(), bytes.size(), path);
}

std::string SerializeNpy(const NpyArray& a) {
  std::size_t count = 1;
  for (std::size_t d : a.shape)
    if (MulOverflows(count, d, &count)) throw Error(OriginOr(a) + ": shape too large");
  if (a.data.size() != count * a.itemsize)
    throw Error(OriginOr(a) + ": " + std::to_string(a.data.size()) + " data bytes, shape " +
                a.shape_string() + " of '" + a.descr() + "' needs " +
                std::to_string(count * a.itemsize));
  std::string header = "{'descr': '" + a.descr() +
                       "', 'fortran_order': " + (a.fortran_order ? "True" : "False") +
                       ", 'shape': " + ShapeRepr(a.shape) + ", }";
  if (!a.shape.empty()) {
    const std::size_t growth = a.shape[a.fortran_order ? a.shape.size() - 1 : 0];
    header.append(kGrowthAxisMaxDigits - std::to_string(growth).size(), ' ');
  }
  const std::size_t hlen = header.size() + 1;  // with the final '\n'
  std::size_t prefix = kMagicLen + 2 + 2;
  std::size_t pad = kArrayAlign - (prefix + hlen) % kArrayAlign;
  unsigned major = 1;
  if (hlen + pad > 0xffff) {
    major = 2;
    prefix = kMagicLen + 2 + 4;
    pad = kArrayAlign - (prefix + hlen) % kArrayAlign;
  }
  std::string out(kMagic, kMagicLen);
  out.push_back(static_cast<char>(major));
  out.push_back('\0');
  const std::size_t total = hlen + pad;
  std::uint8_t len[4];
  StoreLE(total, major == 1 ? 2 : 4, len);
  out.append(reinterpret_cast<const char*>(len), major == 1 ? 2 : 4);
  out += header;
  out.append(pad, ' ');
  out.push_back('\n');
  out.append(reinterpret_cast<const char*>(a.data.data()), a.data.size());
  return out;
}

void WriteNpy(const std::string& path, const NpyArray& array) {
  WriteFileAtomic(path, SerializeNpy(array));
}

// ---- .npz ----

NpzArchive ReadNpz(const std::string& path, std::size_t max_bytes) {
  return NpzReader(path, max_bytes).ReadAll(nullptr);
}

NpzArchive ReadNpzMembers(const std::string& path, const std::vector<std::string>& names,
                          std::size_t max_bytes) {
  return NpzReader(path, max_bytes).ReadAll(&names);
}

std::vector<std::string> ListNpz(const std::string& path) { return NpzReader(path).names(); }

NpzArchive ParseNpz(const void* bytes, std::size_t size, const std::string& where,
                    std::size_t max_bytes) {
  return NpzReader(bytes, size, where, max_bytes).ReadAll(nullptr);
}

void WriteNpz(const std::string& path, const NpzArchive& arrays, bool compress) {
  if (arrays.empty()) {
    // libzip writes nothing for an empty archive; numpy writes the bare end record.
    WriteFileAtomic(path, std::string("PK\x05\x06", 4) + std::string(18, '\0'));
    return;
  }
  std::vector<std::string> buffers;  // must outlive zip_close
  buffers.reserve(arrays.size());
  for (const auto& kv : arrays) {
    try {
      buffers.push_back(SerializeNpy(kv.second));
    } catch (const Error& e) {
      Fail(path, "member '" + kv.first + "': " + e.what());
    }
  }
  const std::string tmp = TempPathFor(path);
  int code = 0;
  zip_t* z = zip_open(tmp.c_str(), ZIP_CREATE | ZIP_TRUNCATE, &code);
  if (!z) Fail(path, "cannot create temp file: " + ZipErrorString(code));
  auto abandon = [&](const std::string& what) {
    const std::string msg = what + ": " + zip_strerror(z);
    zip_discard(z);
    std::remove(tmp.c_str());
    Fail(path, msg);
  };
  std::size_t i = 0;
  for (const auto& kv : arrays) {
    const std::string& buf = buffers[i++];
    zip_source_t* src = zip_source_buffer(z, buf.data(), buf.size(), 0);
    if (!src) abandon("cannot add member '" + kv.first + "'");
    const zip_int64_t idx =
        zip_file_add(z, (kv.first + ".npy").c_str(), src, ZIP_FL_ENC_UTF_8 | ZIP_FL_OVERWRITE);
    if (idx < 0) {
      zip_source_free(src);
      abandon("cannot add member '" + kv.first + "'");
    }
    if (zip_set_file_compression(z, static_cast<zip_uint64_t>(idx),
                                 compress ? ZIP_CM_DEFLATE : ZIP_CM_STORE, 0) != 0)
      abandon("cannot set compression of '" + kv.first + "'");
  }
  if (zip_close(z) != 0) abandon("cannot write");
  if (std::rename(tmp.c_str(), path.c_str()) != 0) {
    const std::string err = std::strerror(errno);
    std::remove(tmp.c_str());
    Fail(path, "cannot rename temp file into place: " + err);
  }
}

}  // namespace ap
