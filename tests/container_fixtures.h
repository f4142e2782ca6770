// Test helpers for the input-limit tests: small files that claim huge payloads. A zip writer
// whose directory states whatever it is told, a deflate stream of N zero bytes that inflates
// honestly (fixed Huffman codes: 258 zeros in 13 bits, so 2.5 GB fit in 16 MB), its CRC-32
// computed without touching N bytes, and .npy headers for any shape.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace ap::test {

// CRC-32 (zip's) of `bytes` followed by `zeros` zero bytes: the register advanced over the zeros
// by multiplying with x^(8 zeros) mod P (as zlib's crc32_combine), not byte by byte.
inline std::uint32_t Crc32(const std::string& bytes, std::uint64_t zeros = 0) {
  std::uint32_t r = 0xFFFFFFFFu;
  for (unsigned char c : bytes) {
    r ^= c;
    for (int k = 0; k < 8; ++k) r = r & 1 ? (r >> 1) ^ 0xEDB88320u : r >> 1;
  }
  // Reflected polynomial arithmetic mod P: bit 31 is x^0.
  const auto mul = [](std::uint32_t a, std::uint32_t b) {
    std::uint32_t p = 0;
    for (std::uint32_t m = 1u << 31; m != 0; m >>= 1) {
      if (a & m) p ^= b;
      b = b & 1 ? (b >> 1) ^ 0xEDB88320u : b >> 1;
    }
    return p;
  };
  std::uint32_t x2k = 1u << 23;  // x^8: one zero byte
  for (std::uint64_t n = zeros; n != 0; n >>= 1) {
    if (n & 1) r = mul(x2k, r);
    x2k = mul(x2k, x2k);
  }
  return ~r;
}

// A raw deflate stream of `prefix` (a stored block) then `zeros` zero bytes (a fixed-Huffman
// block: a literal 0, then matches of 258 at distance 1).
inline std::string DeflateZeros(const std::string& prefix, std::uint64_t zeros) {
  std::string out;
  std::uint32_t acc = 0;
  int nbits = 0;
  const auto bits = [&](std::uint32_t v, int n) {  // LSB first
    acc |= v << nbits;
    nbits += n;
    while (nbits >= 8) {
      out.push_back(static_cast<char>(acc & 0xFF));
      acc >>= 8;
      nbits -= 8;
    }
  };
  const auto code = [&](std::uint32_t c, int n) {  // Huffman codes go MSB first
    std::uint32_t reversed = 0;
    for (int i = 0; i < n; ++i) reversed |= ((c >> i) & 1) << (n - 1 - i);
    bits(reversed, n);
  };
  bits(0, 1);  // not final, stored
  bits(0, 2);
  if (nbits) bits(0, 8 - nbits);
  const auto len = static_cast<std::uint32_t>(prefix.size());
  bits(len, 16);
  bits(~len & 0xFFFF, 16);
  out += prefix;
  bits(1, 1);  // final, fixed Huffman
  bits(1, 2);
  std::uint64_t left = zeros;
  if (left > 0) {
    code(0x30, 8);  // literal 0
    --left;
  }
  for (; left >= 258; left -= 258) {
    code(0xC5, 8);  // length 258 (symbol 285)
    code(0, 5);     // distance 1
  }
  for (; left > 0; --left) code(0x30, 8);
  code(0, 7);  // end of block
  if (nbits) bits(0, 8 - nbits);
  return out;
}

struct ZipMember {
  std::string name;
  int method = 0;    // 0 stored, 8 deflated
  std::string data;  // as stored (compressed for method 8)
  std::uint32_t crc = 0;
  std::uint32_t size = 0;  // the inflated size the directory states
};

// A zip archive (no zip64) of `members`, their directory entries as given.
inline std::string ZipOf(const std::vector<ZipMember>& members) {
  std::string out, dir;
  const auto u16 = [](std::string* s, std::uint32_t v) {
    s->push_back(static_cast<char>(v & 0xFF));
    s->push_back(static_cast<char>((v >> 8) & 0xFF));
  };
  const auto u32 = [&](std::string* s, std::uint32_t v) {
    u16(s, v & 0xFFFF);
    u16(s, v >> 16);
  };
  for (const ZipMember& m : members) {
    const auto offset = static_cast<std::uint32_t>(out.size());
    const auto common = [&](std::string* s) {
      u16(s, 20);  // version needed
      u16(s, 0);   // flags
      u16(s, static_cast<std::uint32_t>(m.method));
      u16(s, 0);     // time
      u16(s, 0x21);  // date: 1980-01-01
      u32(s, m.crc);
      u32(s, static_cast<std::uint32_t>(m.data.size()));
      u32(s, m.size);
      u16(s, static_cast<std::uint32_t>(m.name.size()));
      u16(s, 0);  // extra
    };
    u32(&out, 0x04034B50);
    common(&out);
    out += m.name + m.data;
    u32(&dir, 0x02014B50);
    u16(&dir, 20);  // made by
    common(&dir);
    u16(&dir, 0);  // comment
    u16(&dir, 0);  // disk
    u16(&dir, 0);  // internal attributes
    u32(&dir, 0);  // external attributes
    u32(&dir, offset);
    dir += m.name;
  }
  const auto dir_offset = static_cast<std::uint32_t>(out.size());
  out += dir;
  u32(&out, 0x06054B50);
  u16(&out, 0);
  u16(&out, 0);
  u16(&out, static_cast<std::uint32_t>(members.size()));
  u16(&out, static_cast<std::uint32_t>(members.size()));
  u32(&out, static_cast<std::uint32_t>(dir.size()));
  u32(&out, dir_offset);
  u16(&out, 0);
  return out;
}

// An .npy header (format 1.0, 64-byte aligned) for `shape_text` ("(2000000, 156)") of `descr`.
inline std::string NpyHeader(const std::string& descr, const std::string& shape_text) {
  std::string dict =
      "{'descr': '" + descr + "', 'fortran_order': False, 'shape': " + shape_text + ", }";
  while ((10 + dict.size() + 1) % 64 != 0) dict.push_back(' ');
  dict.push_back('\n');
  const auto n = static_cast<std::uint32_t>(dict.size());
  return std::string("\x93NUMPY\x01\x00", 8) + static_cast<char>(n & 0xFF) +
         static_cast<char>(n >> 8) + dict;
}

// An .npz member "NAME.npy" of `header` followed by `zeros` zero bytes, deflated honestly.
inline ZipMember DeflatedZerosMember(const std::string& name, const std::string& header,
                                     std::uint64_t zeros) {
  return {name + ".npy", 8, DeflateZeros(header, zeros), Crc32(header, zeros),
          static_cast<std::uint32_t>(header.size() + zeros)};
}

}  // namespace ap::test
