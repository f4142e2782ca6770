// .npy/.npz: hand-assembled byte-exact numpy files for every dtype, Fortran order, strings,
// header versions, malformed input errors, writer byte-exactness, npz round trips (stored and
// deflated) and archives written by Python's zipfile the way np.savez does.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>

#include "../motion_fixtures.h"
#include "core/error.h"
#include "io/npy.h"

namespace ap {
namespace {

namespace fs = std::filesystem;

// A .npy file as numpy lays it out: magic, version, little-endian header length, the header
// dict padded with spaces to header_len - 1 bytes, '\n', then the raw data.
std::string NpyFile(const std::string& dict, std::size_t header_len, const std::string& data,
                    int major = 1) {
  std::string s("\x93NUMPY", 6);
  s.push_back(static_cast<char>(major));
  s.push_back('\0');
  const int len_bytes = major == 1 ? 2 : 4;
  for (int i = 0; i < len_bytes; ++i)
    s.push_back(static_cast<char>((header_len >> (8 * i)) & 0xff));
  EXPECT_LT(dict.size(), header_len);
  s += dict + std::string(header_len - 1 - dict.size(), ' ') + "\n" + data;
  return s;
}

NpyArray Parse(const std::string& bytes) { return ParseNpy(bytes.data(), bytes.size(), "test"); }

std::string ErrorOf(const std::string& bytes) {
  try {
    Parse(bytes);
  } catch (const Error& e) {
    return e.what();
  }
  return "(no error)";
}

using test::Slurp;

// np.save("x.npy", np.array([[1.0, -2.0, 0.5], [3.0, 0.0, -0.25]])) with numpy >= 1.23.
const std::string kF8Data = std::string(
    "\x00\x00\x00\x00\x00\x00\xf0\x3f"
    "\x00\x00\x00\x00\x00\x00\x00\xc0"
    "\x00\x00\x00\x00\x00\x00\xe0\x3f"
    "\x00\x00\x00\x00\x00\x00\x08\x40"
    "\x00\x00\x00\x00\x00\x00\x00\x00"
    "\x00\x00\x00\x00\x00\x00\xd0\xbf",
    48);

std::string NumpyF8File() {
  // 59 characters of dict, 20 spaces of numpy's growth-axis room (21 - len("2")), padding to
  // a 64-byte boundary: header length 118 ('v'), data at offset 128.
  std::string s("\x93NUMPY\x01\x00\x76\x00", 10);
  s += "{'descr': '<f8', 'fortran_order': False, 'shape': (2, 3), }";
  s += std::string(117 - 59, ' ') + "\n";
  EXPECT_EQ(s.size(), 128u);
  return s + kF8Data;
}

TEST(Npy, HandAssembledFloat64AndWriterIsByteExact) {
  const std::string file = NumpyF8File();
  const NpyArray a = Parse(file);
  EXPECT_EQ(a.type, NpyType::kFloat64);
  EXPECT_EQ(a.descr(), "<f8");
  EXPECT_EQ(a.shape, (std::vector<std::size_t>{2, 3}));
  EXPECT_FALSE(a.fortran_order);
  EXPECT_EQ(a.ToDoubles(), (std::vector<double>{1.0, -2.0, 0.5, 3.0, 0.0, -0.25}));
  const NpyArray b = NpyArray::FromDoubles({2, 3}, {1.0, -2.0, 0.5, 3.0, 0.0, -0.25});
  EXPECT_EQ(SerializeNpy(b), file);
  EXPECT_EQ(SerializeNpy(a), file);
}

TEST(Npy, OldNumpyPaddingIsRead) {
  // numpy < 1.23 had no growth room: np.save of np.arange(3.0) has header length 70 ('F').
  const std::string file = NpyFile("{'descr': '<f8', 'fortran_order': False, 'shape': (3,), }", 70,
                                   kF8Data.substr(0, 24));
  EXPECT_EQ(file.size(), 80u + 24u);
  const NpyArray a = Parse(file);
  EXPECT_EQ(a.shape, (std::vector<std::size_t>{3}));
  EXPECT_EQ(a.ToDoubles(), (std::vector<double>{1.0, -2.0, 0.5}));
  // Python 2 wrote longs ("3L") and some writers use double quotes.
  const NpyArray c =
      Parse(NpyFile("{\"descr\": \"<f8\", \"fortran_order\": False, \"shape\": (3L,)}", 70,
                    kF8Data.substr(0, 24)));
  EXPECT_EQ(c.ToDoubles(), a.ToDoubles());
}

struct DtypeCase {
  const char* descr;
  std::string data;
  std::vector<double> values;
  NpyType type;
};

TEST(Npy, EveryNumericDtype) {
  const std::vector<DtypeCase> cases = {
      {"<f4", std::string("\x00\x00\xc0\x3f\x00\x00\x00\xc0", 8), {1.5, -2.0}, NpyType::kFloat32},
      {"<i4", std::string("\xff\xff\xff\xff\x02\x01\x00\x00", 8), {-1, 258}, NpyType::kInt32},
      {"<i8",
       std::string("\xfe\xff\xff\xff\xff\xff\xff\xff\x00\x00\x00\x00\x00\x01\x00\x00", 16),
       {-2, 1099511627776.0},
       NpyType::kInt64},
      {"|u1", std::string("\x00\xff", 2), {0, 255}, NpyType::kUInt8},
      {"|i1", std::string("\x80\x7f", 2), {-128, 127}, NpyType::kInt8},
      {"|b1", std::string("\x01\x00", 2), {1, 0}, NpyType::kBool},
      {"<i2", std::string("\x00\x80\x01\x00", 4), {-32768, 1}, NpyType::kInt16},
      {"<u2", std::string("\xff\xff\x00\x01", 4), {65535, 256}, NpyType::kUInt16},
      {"<u4",
       std::string("\xff\xff\xff\xff\x00\x00\x00\x80", 8),
       {4294967295.0, 2147483648.0},
       NpyType::kUInt32},
      {"<u8",
       std::string("\x00\x00\x00\x00\x00\x00\x20\x00\x01\x00\x00\x00\x00\x00\x00\x00", 16),
       {9007199254740992.0, 1},
       NpyType::kUInt64},
      {"<f8", kF8Data.substr(0, 16), {1.0, -2.0}, NpyType::kFloat64},
  };
  for (const DtypeCase& c : cases) {
    const std::string dict =
        std::string("{'descr': '") + c.descr + "', 'fortran_order': False, 'shape': (2,), }";
    const std::string file = NpyFile(dict, 118, c.data);
    const NpyArray a = Parse(file);
    EXPECT_EQ(a.type, c.type) << c.descr;
    EXPECT_EQ(a.descr(), c.descr);
    EXPECT_EQ(a.ToDoubles(), c.values) << c.descr;
    // The writer reproduces numpy's bytes exactly (dict + growth room, 128-byte data offset).
    EXPECT_EQ(SerializeNpy(a), file) << c.descr;
  }
  // '=' (native) and a bare '?' are accepted too.
  EXPECT_EQ(Parse(NpyFile("{'descr': '=f4', 'fortran_order': False, 'shape': (2,), }", 118,
                          cases[0].data))
                .ToDoubles(),
            cases[0].values);
  EXPECT_EQ(Parse(NpyFile("{'descr': '?', 'fortran_order': False, 'shape': (2,), }", 118,
                          std::string("\x00\x01", 2)))
                .ToDoubles(),
            (std::vector<double>{0, 1}));
}

TEST(Npy, FortranOrderIsReturnedInCOrder) {
  // np.asfortranarray([[1, 2, 3], [4, 5, 6]], dtype='<i4'): stored column by column.
  std::string data;
  for (int v : {1, 4, 2, 5, 3, 6}) data += std::string{static_cast<char>(v), 0, 0, 0};
  // Fortran order: numpy's growth room counts the digits of the last axis (3).
  const std::string file =
      NpyFile("{'descr': '<i4', 'fortran_order': True, 'shape': (2, 3), }", 118, data);
  const NpyArray a = Parse(file);
  EXPECT_TRUE(a.fortran_order);
  EXPECT_EQ(a.ToDoubles(), (std::vector<double>{1, 2, 3, 4, 5, 6}));
  EXPECT_EQ(SerializeNpy(a), file);

  // 3-D: value(i, j, k) = 100 i + 10 j + k stored at i + 2 j + 6 k.
  std::vector<double> stored(24);
  for (int i = 0; i < 2; ++i)
    for (int j = 0; j < 3; ++j)
      for (int k = 0; k < 4; ++k) stored[i + 2 * j + 6 * k] = 100 * i + 10 * j + k;
  NpyArray b = NpyArray::FromDoubles({2, 3, 4}, stored);
  b.fortran_order = true;
  const std::vector<double> c = Parse(SerializeNpy(b)).ToDoubles();
  for (int i = 0; i < 2; ++i)
    for (int j = 0; j < 3; ++j)
      for (int k = 0; k < 4; ++k) EXPECT_EQ(c[i * 12 + j * 4 + k], 100 * i + 10 * j + k);
}

std::string Utf32(const std::u32string& s, std::size_t n) {
  std::string out;
  for (std::size_t i = 0; i < n; ++i) {
    const std::uint32_t cp = i < s.size() ? static_cast<std::uint32_t>(s[i]) : 0;
    for (int b = 0; b < 4; ++b) out.push_back(static_cast<char>((cp >> (8 * b)) & 0xff));
  }
  return out;
}

TEST(Npy, UnicodeStrings) {
  // np.save(f, np.array("female")): a 0-d '<U6', UTF-32LE, no growth room for a 0-d shape.
  const std::string file =
      NpyFile("{'descr': '<U6', 'fortran_order': False, 'shape': (), }", 118, Utf32(U"female", 6));
  const NpyArray a = Parse(file);
  EXPECT_EQ(a.type, NpyType::kUnicode);
  EXPECT_EQ(a.itemsize, 24u);
  EXPECT_EQ(a.size(), 1u);
  EXPECT_EQ(a.ToString(), "female");
  EXPECT_EQ(SerializeNpy(NpyArray::FromUnicode("female")), file);
  EXPECT_THROW(a.ToDoubles(), Error);

  // np.array(["ab", "\u00e9\u20ac", "\U0001F600"]): '<U2' padded with NULs.
  const std::string data = Utf32(U"ab", 2) + Utf32(U"\u00e9\u20ac", 2) + Utf32(U"\U0001F600", 2);
  const NpyArray b =
      Parse(NpyFile("{'descr': '<U2', 'fortran_order': False, 'shape': (3,), }", 118, data));
  EXPECT_EQ(b.ToStrings(),
            (std::vector<std::string>{"ab", "\xc3\xa9\xe2\x82\xac", "\xf0\x9f\x98\x80"}));
  EXPECT_EQ(NpyArray::FromUnicode("\xc3\xa9\xe2\x82\xac").ToString(), "\xc3\xa9\xe2\x82\xac");
}

TEST(Npy, ByteStrings) {
  // np.array(b"female"): '|S6'.
  const std::string file =
      NpyFile("{'descr': '|S6', 'fortran_order': False, 'shape': (), }", 118, "female");
  const NpyArray a = Parse(file);
  EXPECT_EQ(a.type, NpyType::kBytes);
  EXPECT_EQ(a.ToString(), "female");
  EXPECT_EQ(SerializeNpy(NpyArray::FromBytes("female")), file);
  const NpyArray b = Parse(NpyFile("{'descr': '|S4', 'fortran_order': False, 'shape': (2,), }", 118,
                                   std::string("ab\0\0abcd", 8)));
  EXPECT_EQ(b.ToStrings(), (std::vector<std::string>{"ab", "abcd"}));
  EXPECT_THROW(b.ToString(), Error);  // two elements
}

TEST(Npy, HeaderVersions2And3) {
  const std::string dict = "{'descr': '<f8', 'fortran_order': False, 'shape': (2,), }";
  EXPECT_EQ(Parse(NpyFile(dict, 116, kF8Data.substr(0, 16), 2)).ToDoubles(),
            (std::vector<double>{1.0, -2.0}));
  EXPECT_EQ(Parse(NpyFile(dict, 116, kF8Data.substr(0, 16), 3)).ToDoubles(),
            (std::vector<double>{1.0, -2.0}));
}

TEST(Npy, ZeroSizedAndScalar) {
  const NpyArray a = Parse(SerializeNpy(NpyArray::FromDoubles({0, 3}, {})));
  EXPECT_EQ(a.shape, (std::vector<std::size_t>{0, 3}));
  EXPECT_TRUE(a.ToDoubles().empty());
  const NpyArray s = Parse(SerializeNpy(NpyArray::FromDoubles({}, {120.0})));
  EXPECT_EQ(s.ToScalar(), 120.0);
  EXPECT_THROW(a.ToScalar(), Error);
}

TEST(Npy, MalformedInputsGiveUsefulErrors) {
  const std::string good = NumpyF8File();
  auto with_dict = [](const std::string& dict, const std::string& data = kF8Data) {
    return NpyFile(dict, 118, data);
  };
  struct Case {
    std::string bytes, expect;
  };
  const std::vector<Case> cases = {
      {"", "truncated"},
      {"\x93NUM", "truncated"},
      {std::string("\x93NUMPY\x01\x00", 8), "truncated header"},
      {"PK\x03\x04 some zip", "zip"},
      {"GIF89a..........", "bad magic"},
      {good.substr(0, 60), "truncated header"},
      {good.substr(0, 128 + 47), "data shorter than the shape says"},
      {std::string("\x93NUMPY\x04\x00", 8) + good.substr(8), "version 4.0"},
      {with_dict("{'descr': '>f8', 'fortran_order': False, 'shape': (2, 3), }"), "big-endian"},
      {with_dict("{'descr': '>U2', 'fortran_order': False, 'shape': (2, 3), }"), "big-endian"},
      {with_dict("{'descr': '|O', 'fortran_order': False, 'shape': (2,), }"), "object arrays"},
      {with_dict("{'descr': '<c16', 'fortran_order': False, 'shape': (2,), }"),
       "unsupported dtype '<c16'"},
      {with_dict("{'descr': '<f2', 'fortran_order': False, 'shape': (2,), }"),
       "unsupported dtype '<f2'"},
      {with_dict("{'descr': '<x7', 'fortran_order': False, 'shape': (2,), }"), "unsupported dtype"},
      // Found by fuzz_npy: zero-width strings let a shape of 1.5e9 pass the size check.
      {with_dict("{'descr': '|S0', 'fortran_order': False, 'shape': (1, 1464959655), }"),
       "unsupported dtype '|S0': zero-width strings"},
      {with_dict("{'descr': '<U0', 'fortran_order': False, 'shape': (3,), }"),
       "zero-width strings"},
      {with_dict("{'descr': [('a', '<f4')], 'fortran_order': False, 'shape': (2,), }"),
       "structured"},
      {with_dict("{'descr': '<f8', 'fortran_order': False, 'shape': (2, -3), }"), "malformed"},
      {with_dict("{'descr': '<f8', 'fortran_order': False, }"), "missing key 'shape'"},
      {with_dict("{'descr': '<f8', 'fortran_order': Maybe, 'shape': (2,), }"), "True or False"},
      {with_dict("{'descr': '<f8', 'fortran_order': False, 'shape': (2,), 'x': 1}"),
       "unexpected key 'x'"},
      {with_dict("{'descr': '<f8, 'fortran_order': False, 'shape': (2,), }"), "malformed"},
      {with_dict("'descr': '<f8'"), "malformed"},
      {with_dict("{'descr': '<f8', 'fortran_order': False, 'shape': (2,), } junk"),
       "text after the header dict"},
      {with_dict("{'descr': '<f8', 'fortran_order': False, 'shape': "
                 "(4294967296, 4294967296, 4294967296), }"),
       "too large"},
  };
  for (const Case& c : cases) {
    const std::string msg = ErrorOf(c.bytes);
    EXPECT_NE(msg.find("test: "), std::string::npos) << msg;
    EXPECT_NE(msg.find(c.expect), std::string::npos) << "expected '" << c.expect << "' in: " << msg;
  }
}

TEST(Npy, EveryPrefixOfAValidFileIsAnError) {
  const std::string good = NumpyF8File();
  for (std::size_t n = 0; n < good.size(); ++n)
    EXPECT_THROW(ParseNpy(good.data(), n, "prefix"), Error) << n;
  EXPECT_NO_THROW(ParseNpy(good.data(), good.size(), "whole"));
}

TEST(Npy, FileWriteReadAndErrorsNameTheFile) {
  const test::TempDir tmp("ap_test_npy");
  const std::string& dir = tmp.path();
  const std::string path = dir + "/a.npy";
  WriteNpy(path, NpyArray::FromDoubles({2, 3}, {1.0, -2.0, 0.5, 3.0, 0.0, -0.25}));
  EXPECT_EQ(Slurp(path), NumpyF8File());
  // Overwriting replaces the file and leaves no temp file behind.
  WriteNpy(path, NpyArray::FromInt64({1}, {42}));
  EXPECT_EQ(ReadNpy(path).ToDoubles(), std::vector<double>{42});
  int files = 0;
  for (const auto& e : fs::directory_iterator(dir)) files += e.is_regular_file();
  EXPECT_EQ(files, 1);

  std::ofstream(dir + "/bad.npy") << "not numpy";
  try {
    ReadNpy(dir + "/bad.npy");
    ADD_FAILURE() << "no error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find(dir + "/bad.npy: bad magic"), std::string::npos)
        << e.what();
  }
  EXPECT_THROW(ReadNpy(dir + "/missing.npy"), Error);
  EXPECT_THROW(WriteNpy(dir + "/no/such/dir/x.npy", NpyArray::FromInt64({1}, {1})), Error);
}

void ExpectSame(const NpyArray& a, const NpyArray& b, const std::string& name) {
  EXPECT_EQ(a.type, b.type) << name;
  EXPECT_EQ(a.itemsize, b.itemsize) << name;
  EXPECT_EQ(a.shape, b.shape) << name;
  EXPECT_EQ(a.fortran_order, b.fortran_order) << name;
  EXPECT_EQ(a.data, b.data) << name;
}

TEST(Npz, RoundTripStoredAndDeflated) {
  const test::TempDir tmp("ap_test_npy");
  const std::string& dir = tmp.path();
  NpzArchive in;
  in["poses"] = NpyArray::FromDoubles({2, 3}, {1, 2, 3, 4, 5, 6});
  in["f32"] = NpyArray::FromFloats({3}, {0.5f, -1.0f, 3.25f});
  in["ids"] = NpyArray::FromInt64({2}, {-7, 1ll << 50});
  in["i32"] = NpyArray::FromInt32({}, {9});
  in["gender"] = NpyArray::FromUnicode("female");
  in["bytes"] = NpyArray::FromBytes("male");
  in["zeros"] = NpyArray::FromDoubles({1000}, std::vector<double>(1000, 0.0));
  NpyArray fortran = NpyArray::FromDoubles({2, 2}, {1, 3, 2, 4});
  fortran.fortran_order = true;
  in["fortran"] = fortran;
  for (bool compress : {false, true}) {
    const std::string path = dir + (compress ? "/c.npz" : "/s.npz");
    WriteNpz(path, in, compress);
    const NpzArchive out = ReadNpz(path);
    ASSERT_EQ(out.size(), in.size());
    for (const auto& kv : in) {
      ASSERT_TRUE(out.count(kv.first)) << kv.first;
      ExpectSame(out.at(kv.first), kv.second, kv.first);
      EXPECT_EQ(out.at(kv.first).origin, path + ":" + kv.first);
    }
    EXPECT_EQ(out.at("fortran").ToDoubles(), (std::vector<double>{1, 2, 3, 4}));
    EXPECT_EQ(out.at("gender").ToString(), "female");
    EXPECT_EQ(out.at("bytes").ToString(), "male");
  }
  // 8000 bytes of zeros: stored keeps them, deflate squeezes them.
  EXPECT_GT(fs::file_size(dir + "/s.npz"), 8000u);
  EXPECT_LT(fs::file_size(dir + "/c.npz"), 4000u);

  const std::vector<std::string> names = ListNpz(dir + "/s.npz");
  EXPECT_EQ(names.size(), in.size());
  const NpzArchive some = ReadNpzMembers(dir + "/c.npz", {"poses", "gender", "absent"});
  EXPECT_EQ(some.size(), 2u);
  EXPECT_TRUE(some.count("poses") && some.count("gender"));
  EXPECT_THROW(ReadNpz(dir + "/s.npz", 1000), Error);  // "zeros" is over the member limit

  WriteNpz(dir + "/empty.npz", {});
  EXPECT_TRUE(ReadNpz(dir + "/empty.npz").empty());
}

TEST(Npz, ReadsArchivesWrittenByPythonZipfileLikeNumpy) {
  // fuzz/seeds/npy/savez*.npz were written with zipfile exactly as np.savez /
  // np.savez_compressed do (zip64 extra fields, stored / deflated): a = [[1, 2, 3], [4, 5, 6]],
  // gender = "male" ('<U4').
  for (const char* name : {"savez.npz", "savez_compressed.npz"}) {
    const test::TempDir dir("ap_npz_seed");
    const std::string path = test::DecodedSeed(name, dir);
    const NpzArchive npz = ReadNpz(path);
    ASSERT_EQ(npz.size(), 2u) << name;
    EXPECT_EQ(npz.at("a").shape, (std::vector<std::size_t>{2, 3}));
    EXPECT_EQ(npz.at("a").ToDoubles(), (std::vector<double>{1, 2, 3, 4, 5, 6}));
    EXPECT_EQ(npz.at("gender").ToString(), "male");
    const std::string bytes = Slurp(path);
    const NpzArchive mem = ParseNpz(bytes.data(), bytes.size(), name);
    EXPECT_EQ(mem.at("a").ToDoubles(), npz.at("a").ToDoubles());
  }
}

TEST(Npz, ErrorsNameFileAndMember) {
  const test::TempDir tmp("ap_test_npy");
  const std::string& dir = tmp.path();
  const std::string path = dir + "/x.npz";
  WriteNpz(path, {{"poses", NpyArray::FromDoubles({2}, {1, 2})}});
  std::string bytes = Slurp(path);
  const std::size_t at = bytes.find("NUMPY");
  ASSERT_NE(at, std::string::npos);
  bytes[at] = 'X';  // breaks the member's magic (and its CRC)
  std::ofstream(path, std::ios::binary | std::ios::trunc) << bytes;
  try {
    ReadNpz(path);
    ADD_FAILURE() << "no error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find(path + ":poses.npy"), std::string::npos) << e.what();
  }
  std::ofstream(dir + "/notzip.npz") << "hello";
  try {
    ReadNpz(dir + "/notzip.npz");
    ADD_FAILURE() << "no error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("notzip.npz: not an .npz"), std::string::npos) << e.what();
  }
  EXPECT_THROW(ReadNpz(dir + "/missing.npz"), Error);
  EXPECT_THROW(ParseNpz("PK\x03\x04", 4, "mem"), Error);
}

TEST(Npz, FailedWriteLeavesTheOldFile) {
  const test::TempDir tmp("ap_test_npy");
  const std::string& dir = tmp.path();
  const std::string path = dir + "/keep.npz";
  WriteNpz(path, {{"a", NpyArray::FromDoubles({1}, {5})}});
  const std::string before = Slurp(path);
  NpyArray broken = NpyArray::FromDoubles({2}, {1, 2});
  broken.shape = {3};  // data no longer matches the shape
  EXPECT_THROW(WriteNpz(path, {{"a", broken}}), Error);
  EXPECT_EQ(Slurp(path), before);
  EXPECT_THROW(WriteNpz(dir + "/no/such/dir/x.npz", {{"a", NpyArray::FromDoubles({1}, {5})}}),
               Error);
  int files = 0;
  for (const auto& e : fs::directory_iterator(dir)) files += e.is_regular_file();
  EXPECT_EQ(files, 1);
}

}  // namespace
}  // namespace ap
