// safetensors reader and writer; see safetensors.h.
#include "core/safetensors.h"

#include <algorithm>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <limits>
#include <nlohmann/json.hpp>
#include <sstream>

#include "core/atomic_file.h"
#include "core/error.h"
#include "core/input_limits.h"
#include "core/json_limits.h"

namespace ap {

namespace {

// The reference implementation allows 100 MiB; ours hold a few kB (the config, the self-check),
// and a header is parsed into a tree several times its size.
constexpr std::uint64_t kMaxHeader = std::uint64_t(16) << 20;

[[noreturn]] void Fail(const std::string& origin, const std::string& what) {
  throw Error(origin + ": " + what);
}

bool DTypeFromName(const std::string& s, TensorDType* t) {
  if (s == "F32")
    *t = TensorDType::kF32;
  else if (s == "F16")
    *t = TensorDType::kF16;
  else if (s == "BF16")
    *t = TensorDType::kBF16;
  else
    return false;
  return true;
}

std::string ShapeString(const std::vector<std::int64_t>& shape) {
  std::ostringstream s;
  s << "[";
  for (std::size_t i = 0; i < shape.size(); ++i) s << (i ? ", " : "") << shape[i];
  s << "]";
  return s.str();
}

std::uint32_t Load32(const std::uint8_t* p) {
  return std::uint32_t(p[0]) | std::uint32_t(p[1]) << 8 | std::uint32_t(p[2]) << 16 |
         std::uint32_t(p[3]) << 24;
}

float BitsToFloat(std::uint32_t u) {
  float f;
  std::memcpy(&f, &u, 4);
  return f;
}

}  // namespace

const char* TensorDTypeName(TensorDType t) {
  switch (t) {
    case TensorDType::kF32:
      return "F32";
    case TensorDType::kF16:
      return "F16";
    case TensorDType::kBF16:
      return "BF16";
  }
  return "?";
}

std::size_t TensorDTypeSize(TensorDType t) { return t == TensorDType::kF32 ? 4 : 2; }

float HalfToFloat(std::uint16_t h) {
  const std::uint32_t sign = std::uint32_t(h & 0x8000u) << 16;
  const std::uint32_t exp = (h >> 10) & 0x1Fu;
  std::uint32_t mant = h & 0x3FFu;
  std::uint32_t bits;
  if (exp == 0) {
    if (mant == 0) {
      bits = sign;
    } else {  // subnormal: normalise
      int e = -1;
      do {
        ++e;
        mant <<= 1;
      } while ((mant & 0x400u) == 0);
      mant &= 0x3FFu;
      bits = sign | std::uint32_t(127 - 15 - e) << 23 | mant << 13;
    }
  } else if (exp == 0x1F) {
    bits = sign | 0x7F800000u | mant << 13;
  } else {
    bits = sign | (exp + 112u) << 23 | mant << 13;
  }
  return BitsToFloat(bits);
}

std::uint16_t FloatToHalf(float f) {
  std::uint32_t x;
  std::memcpy(&x, &f, 4);
  const std::uint16_t sign = std::uint16_t((x >> 16) & 0x8000u);
  const std::uint32_t absx = x & 0x7FFFFFFFu;
  if (absx >= 0x7F800000u) {  // inf or NaN
    return std::uint16_t(sign | 0x7C00u | (absx > 0x7F800000u ? 0x200u : 0u));
  }
  if (absx >= 0x477FF000u) return std::uint16_t(sign | 0x7C00u);  // rounds to >= 65520: inf
  if (absx < 0x38800000u) {               // below the smallest normal half: subnormal or zero
    if (absx < 0x33000000u) return sign;  // < 2^-25 rounds to zero
    const std::uint32_t e = absx >> 23;
    const std::uint32_t m = (absx & 0x7FFFFFu) | 0x800000u;
    // value = m * 2^(e-150); the half subnormal unit is 2^-24, so h = m >> (126 - e).
    const std::uint32_t shift = 126u - e;
    std::uint32_t h = m >> shift;
    const std::uint32_t rem = m & ((1u << shift) - 1u);
    const std::uint32_t half = 1u << (shift - 1u);
    if (rem > half || (rem == half && (h & 1u))) ++h;
    return std::uint16_t(sign | h);
  }
  std::uint32_t h = ((absx >> 13) - (112u << 10));
  const std::uint32_t rem = absx & 0x1FFFu;
  if (rem > 0x1000u || (rem == 0x1000u && (h & 1u))) ++h;  // carry into exponent is correct
  return std::uint16_t(sign | h);
}

std::int64_t SafeTensors::Entry::numel() const {
  std::int64_t n = 1;
  for (std::int64_t d : shape) n *= d;
  return n;
}

SafeTensors SafeTensors::Load(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) Fail(path, "cannot open weights file");
  CheckFileSize(path);  // before anything is read
  in.seekg(0, std::ios::end);
  const std::streamoff size = in.tellg();
  if (size < 0) Fail(path, "cannot read weights file");
  in.seekg(0, std::ios::beg);
  // The header, validated against the file's size, then the data section straight into place.
  std::uint8_t len[8] = {};
  if (size >= 8 && !in.read(reinterpret_cast<char*>(len), 8)) Fail(path, "read error");
  const std::uint64_t n = HeaderLength(len, static_cast<std::size_t>(size), path);
  std::string header(static_cast<std::size_t>(n), '\0');
  if (n > 0 && !in.read(&header[0], static_cast<std::streamsize>(n))) Fail(path, "read error");
  SafeTensors st =
      FromHeader(header.data(), header.size(), static_cast<std::size_t>(size) - 8 - n, path);
  st.data_.resize(static_cast<std::size_t>(size) - 8 - n);
  if (!st.data_.empty() && !in.read(reinterpret_cast<char*>(st.data_.data()),
                                    static_cast<std::streamsize>(st.data_.size())))
    Fail(path, "read error");
  return st;
}

SafeTensors SafeTensors::Parse(const std::uint8_t* data, std::size_t size,
                               const std::string& origin) {
  const std::uint64_t n = HeaderLength(data, size, origin);
  const char* hb = reinterpret_cast<const char*>(data + 8);
  SafeTensors st = FromHeader(hb, static_cast<std::size_t>(n), size - 8 - n, origin);
  st.data_.assign(data + 8 + n, data + size);
  return st;
}

std::uint64_t SafeTensors::HeaderLength(const std::uint8_t* data, std::size_t size,
                                        const std::string& origin) {
  if (size < 8)
    Fail(origin, "truncated: " + std::to_string(size) +
                     " bytes, a safetensors file starts with an 8-byte header length");
  std::uint64_t n = 0;
  for (int i = 7; i >= 0; --i) n = n << 8 | data[i];
  CheckInputSize(origin, "the header length is implausibly large:", n, kMaxHeader);
  if (n > size - 8)
    Fail(origin, "truncated: header says " + std::to_string(n) + " bytes of JSON, the file has " +
                     std::to_string(size - 8) + " after the length");
  return n;
}

SafeTensors SafeTensors::FromHeader(const char* hb, std::size_t n, std::size_t data_size,
                                    const std::string& origin) {
  SafeTensors st;
  st.origin_ = origin;
  nlohmann::json header = ParseJsonBounded(hb, hb + n, origin);
  if (header.is_discarded()) Fail(origin, "header is not valid JSON");
  if (!header.is_object()) Fail(origin, "header must be a JSON object");
  std::vector<std::pair<std::size_t, std::size_t>> ranges;
  for (auto it = header.begin(); it != header.end(); ++it) {
    const std::string& name = it.key();
    const nlohmann::json& v = it.value();
    if (name == "__metadata__") {
      if (!v.is_object()) Fail(origin, "__metadata__ must be an object of strings");
      for (auto m = v.begin(); m != v.end(); ++m) {
        if (!m.value().is_string())
          Fail(origin, "__metadata__['" + m.key() + "'] must be a string");
        st.metadata_[m.key()] = m.value().get<std::string>();
      }
      continue;
    }
    const std::string where = origin + ": tensor '" + name + "'";
    if (!v.is_object()) throw Error(where + ": entry must be an object");
    Entry e;
    auto dt = v.find("dtype");
    if (dt == v.end() || !dt->is_string()) throw Error(where + ": missing string 'dtype'");
    if (!DTypeFromName(dt->get<std::string>(), &e.dtype))
      throw Error(where + ": unsupported dtype '" + dt->get<std::string>() +
                  "' (F32, F16, BF16 are read)");
    auto sh = v.find("shape");
    if (sh == v.end() || !sh->is_array()) throw Error(where + ": missing array 'shape'");
    std::uint64_t numel = 1;
    for (const auto& d : *sh) {
      if (!d.is_number_unsigned()) throw Error(where + ": shape entries must be integers >= 0");
      const std::uint64_t dim = d.get<std::uint64_t>();
      if (dim > (std::uint64_t(1) << 40) || (dim && numel > (std::uint64_t(1) << 40) / dim))
        throw Error(where + ": shape too large");
      numel *= dim;
      e.shape.push_back(static_cast<std::int64_t>(dim));
    }
    auto off = v.find("data_offsets");
    if (off == v.end() || !off->is_array() || off->size() != 2 || !(*off)[0].is_number_unsigned() ||
        !(*off)[1].is_number_unsigned())
      throw Error(where + ": 'data_offsets' must be [begin, end]");
    const std::uint64_t b = (*off)[0].get<std::uint64_t>(), en = (*off)[1].get<std::uint64_t>();
    if (b > en) throw Error(where + ": data_offsets begin > end");
    if (en > data_size)
      throw Error(where + ": truncated: its data ends at byte " + std::to_string(en) +
                  " of a data section of " + std::to_string(data_size) + " bytes");
    if (en - b != numel * TensorDTypeSize(e.dtype))
      throw Error(where + ": " + std::to_string(en - b) + " bytes do not match dtype " +
                  TensorDTypeName(e.dtype) + " and shape " + ShapeString(e.shape));
    e.begin = static_cast<std::size_t>(b);
    e.end = static_cast<std::size_t>(en);
    if (e.end > e.begin) ranges.push_back({e.begin, e.end});
    st.entries_[name] = std::move(e);
  }
  std::sort(ranges.begin(), ranges.end());
  for (std::size_t i = 1; i < ranges.size(); ++i)
    if (ranges[i].first < ranges[i - 1].second) Fail(origin, "tensor data ranges overlap");
  return st;
}

const std::string& SafeTensors::Meta(const std::string& key) const {
  auto it = metadata_.find(key);
  if (it == metadata_.end()) Fail(origin_, "metadata key '" + key + "' is missing");
  return it->second;
}

std::vector<std::string> SafeTensors::Names() const {
  std::vector<std::string> names;
  for (const auto& [k, v] : entries_) names.push_back(k);
  return names;
}

const SafeTensors::Entry& SafeTensors::Info(const std::string& name) const {
  auto it = entries_.find(name);
  if (it == entries_.end()) Fail(origin_, "tensor '" + name + "' is missing");
  return it->second;
}

std::vector<float> SafeTensors::Floats(const std::string& name) const {
  const Entry& e = Info(name);
  const std::size_t n = static_cast<std::size_t>(e.numel());
  std::vector<float> out(n);
  const std::uint8_t* p = data_.data() + e.begin;
  switch (e.dtype) {
    case TensorDType::kF32:
      for (std::size_t i = 0; i < n; ++i) out[i] = BitsToFloat(Load32(p + 4 * i));
      break;
    case TensorDType::kF16:
      for (std::size_t i = 0; i < n; ++i)
        out[i] = HalfToFloat(std::uint16_t(p[2 * i] | p[2 * i + 1] << 8));
      break;
    case TensorDType::kBF16:
      for (std::size_t i = 0; i < n; ++i)
        out[i] = BitsToFloat(std::uint32_t(p[2 * i] | p[2 * i + 1] << 8) << 16);
      break;
  }
  return out;
}

std::vector<float> SafeTensors::Floats(const std::string& name,
                                       const std::vector<std::int64_t>& shape) const {
  const Entry& e = Info(name);
  if (e.shape != shape)
    Fail(origin_, "tensor '" + name + "' has shape " + ShapeString(e.shape) + ", expected " +
                      ShapeString(shape));
  return Floats(name);
}

void SafeTensorsWriter::Add(const std::string& name, const std::vector<std::int64_t>& shape,
                            const float* data, TensorDType dtype) {
  if (name.empty() || name == "__metadata__")
    throw Error("safetensors: bad tensor name '" + name + "'");
  if (tensors_.count(name)) throw Error("safetensors: duplicate tensor '" + name + "'");
  std::size_t n = 1;
  for (std::int64_t d : shape) {
    if (d < 0) throw Error("safetensors: tensor '" + name + "' has a negative dimension");
    n *= static_cast<std::size_t>(d);
  }
  Pending p{dtype, shape, {}};
  if (dtype == TensorDType::kF32) {
    p.bytes.resize(4 * n);
    for (std::size_t i = 0; i < n; ++i) {
      std::uint32_t u;
      std::memcpy(&u, data + i, 4);
      for (int k = 0; k < 4; ++k) p.bytes[4 * i + k] = std::uint8_t(u >> (8 * k));
    }
  } else if (dtype == TensorDType::kF16) {
    p.bytes.resize(2 * n);
    for (std::size_t i = 0; i < n; ++i) {
      const std::uint16_t h = FloatToHalf(data[i]);
      p.bytes[2 * i] = std::uint8_t(h & 0xFF);
      p.bytes[2 * i + 1] = std::uint8_t(h >> 8);
    }
  } else {
    throw Error("safetensors: writing BF16 is not supported");
  }
  tensors_[name] = std::move(p);
}

std::vector<std::uint8_t> SafeTensorsWriter::Serialize() const {
  nlohmann::ordered_json header = nlohmann::ordered_json::object();
  if (!metadata_.empty()) {
    nlohmann::ordered_json m = nlohmann::ordered_json::object();
    for (const auto& [k, v] : metadata_) m[k] = v;
    header["__metadata__"] = m;
  }
  std::size_t offset = 0;
  for (const auto& [name, p] : tensors_) {
    header[name] = {{"dtype", TensorDTypeName(p.dtype)},
                    {"shape", p.shape},
                    {"data_offsets", {offset, offset + p.bytes.size()}}};
    offset += p.bytes.size();
  }
  std::string h = header.dump();
  while ((8 + h.size()) % 8) h.push_back(' ');
  std::vector<std::uint8_t> out(8 + h.size() + offset);
  const std::uint64_t n = h.size();
  for (int i = 0; i < 8; ++i) out[i] = std::uint8_t(n >> (8 * i));
  std::memcpy(out.data() + 8, h.data(), h.size());
  std::size_t pos = 8 + h.size();
  for (const auto& [name, p] : tensors_) {
    if (!p.bytes.empty()) std::memcpy(out.data() + pos, p.bytes.data(), p.bytes.size());
    pos += p.bytes.size();
  }
  return out;
}

void SafeTensorsWriter::Write(const std::string& path) const {
  const std::vector<std::uint8_t> bytes = Serialize();
  WriteFileAtomic(path,
                  std::string_view(reinterpret_cast<const char*>(bytes.data()), bytes.size()));
}

}  // namespace ap
