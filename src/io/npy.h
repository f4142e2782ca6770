// NumPy .npy / .npz files: reading (header versions 1.0/2.0/3.0, little-endian numbers, unicode
// and byte strings, C and Fortran order) and writing (byte-exact with numpy's np.save; .npz via
// libzip, stored or deflated, written atomically). AMASS sequences and SMPL models use these.
#pragma once

#include <cstddef>
#include <cstdint>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "core/input_limits.h"

namespace ap {

enum class NpyType {
  kBool,     // |b1
  kInt8,     // |i1
  kUInt8,    // |u1
  kInt16,    // <i2
  kUInt16,   // <u2
  kInt32,    // <i4
  kUInt32,   // <u4
  kInt64,    // <i8
  kUInt64,   // <u8
  kFloat32,  // <f4
  kFloat64,  // <f8
  kUnicode,  // <U{n}: n UTF-32LE code units per element, NUL padded
  kBytes,    // |S{n}: n bytes per element, NUL padded
};

struct NpyArray {
  NpyType type = NpyType::kFloat64;
  std::size_t itemsize = 8;        // bytes per element (4 n for <U{n}, n for |S{n})
  std::vector<std::size_t> shape;  // empty: a 0-d array (one element)
  bool fortran_order = false;
  std::vector<std::uint8_t> data;  // size() * itemsize bytes, little-endian, storage order
  std::string origin;              // where it came from ("file.npz:poses"), for error messages

  // Number of elements (the product of the shape; 1 for a 0-d array).
  std::size_t size() const;
  std::size_t ndim() const { return shape.size(); }
  bool is_string() const { return type == NpyType::kUnicode || type == NpyType::kBytes; }
  // numpy's dtype string: "<f8", "|b1", "<U5", "|S6".
  std::string descr() const;
  // "(2, 3)" as Python prints the shape.
  std::string shape_string() const;

  // Numeric values converted to double, in C (row-major) order whatever the storage order.
  // Throws ap::Error for string arrays.
  std::vector<double> ToDoubles() const;
  // The single value of a one-element numeric array; throws otherwise.
  double ToScalar() const;
  // String elements in C order, UTF-8 (unicode) or raw bytes (|S), trailing NULs removed as numpy
  // does. Throws ap::Error for numeric arrays.
  std::vector<std::string> ToStrings() const;
  // The single string of a one-element string array; throws otherwise.
  std::string ToString() const;

  // Builders (C order). Throw ap::Error when values.size() does not match the shape.
  static NpyArray FromDoubles(std::vector<std::size_t> shape, const std::vector<double>& values);
  static NpyArray FromFloats(std::vector<std::size_t> shape, const std::vector<float>& values);
  static NpyArray FromInt64(std::vector<std::size_t> shape,
                            const std::vector<std::int64_t>& values);
  static NpyArray FromInt32(std::vector<std::size_t> shape,
                            const std::vector<std::int32_t>& values);
  // A 0-d unicode (<U{n}) array from UTF-8 text, as np.array("male") gives.
  static NpyArray FromUnicode(const std::string& utf8);
  // A 0-d byte-string (|S{n}) array, as np.array(b"male") gives.
  static NpyArray FromBytes(const std::string& bytes);
};

using NpzArchive = std::map<std::string, NpyArray>;  // member name without ".npy" -> array

// Parses a whole .npy file held in memory. `where` names it in error messages. Throws ap::Error
// (bad magic, truncated header, malformed header dict, unsupported or big-endian dtype, object
// arrays, data shorter than the shape says); never crashes on any input. Bytes after the data
// are ignored.
NpyArray ParseNpy(const void* bytes, std::size_t size, const std::string& where);
// ParseNpy of a file of at most kMaxInputBytes (checked before it is read).
NpyArray ReadNpy(const std::string& path);

// The exact bytes np.save writes for this array (format 1.0, or 2.0 for huge headers).
std::string SerializeNpy(const NpyArray& array);
// Writes a .npy file atomically (temp file, then rename). Throws ap::Error on failure.
void WriteNpy(const std::string& path, const NpyArray& array);

// An .npz (zip, stored or deflated) opened for reading: a member's header (dtype, shape) is read
// without inflating its data, so that sizes and shapes are checked before anything large is
// allocated. Each member's stated size is checked against the zip directory (a deflated member
// cannot inflate more than 1032-fold, a stored one is its own size) and its header's shape
// against that size; the members read (Read) may inflate to at most `max_bytes` in all
// (kMaxInputBytes, core/input_limits.h). Errors name the file, the member, the size and the limit.
class NpzReader {
 public:
  explicit NpzReader(const std::string& path, std::size_t max_bytes = kMaxInputBytes);
  // An .npz held in memory (the fuzzer, embedded data); `bytes` must outlive the reader.
  NpzReader(const void* bytes, std::size_t size, const std::string& where,
            std::size_t max_bytes = kMaxInputBytes);
  ~NpzReader();
  NpzReader(const NpzReader&) = delete;
  NpzReader& operator=(const NpzReader&) = delete;

  // The "*.npy" members' names without ".npy", in zip order (other members are skipped).
  const std::vector<std::string>& names() const { return names_; }
  // The member's array without its data (dtype, shape, order, origin "file.npz:poses"), read
  // and checked against the member's size; null when there is no such member.
  const NpyArray* Header(const std::string& name);
  // The member's array with its data. Throws ap::Error for a missing member.
  NpyArray Read(const std::string& name);
  // Every member (`wanted` null) or the named ones present: all headers, then the data.
  NpzArchive ReadAll(const std::vector<std::string>* wanted);

 private:
  struct Member;
  struct Zip;
  void List();
  std::string where_;
  std::size_t max_bytes_;
  std::unique_ptr<Zip> zip_;
  std::vector<std::string> names_;
  std::map<std::string, std::uint64_t> index_;
  std::map<std::string, std::unique_ptr<Member>> headers_;
  std::uint64_t read_bytes_ = 0;
};

// Reads every "*.npy" member of an .npz (NpzReader::ReadAll).
NpzArchive ReadNpz(const std::string& path, std::size_t max_bytes = kMaxInputBytes);
// Reads only the named members (names without ".npy"); missing names are simply absent.
NpzArchive ReadNpzMembers(const std::string& path, const std::vector<std::string>& names,
                          std::size_t max_bytes = kMaxInputBytes);
// Member names (without ".npy") of an .npz, without reading the arrays.
std::vector<std::string> ListNpz(const std::string& path);
// The same from an .npz held in memory (for the fuzzer and for embedded data).
NpzArchive ParseNpz(const void* bytes, std::size_t size, const std::string& where,
                    std::size_t max_bytes = kMaxInputBytes);

// Writes an .npz (members "name.npy", as np.savez, or deflated as np.savez_compressed when
// `compress`), atomically: a temp file in the same folder, then rename. Throws ap::Error.
void WriteNpz(const std::string& path, const NpzArchive& arrays, bool compress = false);

}  // namespace ap
