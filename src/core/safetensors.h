// safetensors files (the model weights the trainer exports and the runtime loads): an 8-byte
// little-endian header length N, N bytes of JSON {name: {dtype, shape, data_offsets}} plus an
// optional "__metadata__" object of string values, then the raw little-endian tensor bytes.
// Torch-free on purpose: the runtime reads weights with this alone. F32 and F16 are written;
// F32, F16 and BF16 are read (converted to float). docs/weights-format.md documents our use.
#pragma once

#include <cstddef>
#include <cstdint>
#include <map>
#include <string>
#include <vector>

namespace ap {

enum class TensorDType { kF32, kF16, kBF16 };

// "F32", "F16", "BF16".
const char* TensorDTypeName(TensorDType t);
std::size_t TensorDTypeSize(TensorDType t);

// IEEE half <-> float, round to nearest even; infinities and NaN are kept.
float HalfToFloat(std::uint16_t h);
std::uint16_t FloatToHalf(float f);

// A safetensors file in memory. All accessors throw ap::Error with the file name and tensor
// name when something is missing or wrong; nothing here crashes on a malformed file.
class SafeTensors {
 public:
  struct Entry {
    TensorDType dtype = TensorDType::kF32;
    std::vector<std::int64_t> shape;
    std::size_t begin = 0, end = 0;  // byte range in the data section
    std::int64_t numel() const;
  };

  // Reads and validates a whole file (header, every entry's dtype, shape and byte range, which
  // must lie inside the data section, match dtype x shape and not overlap). A file over
  // kMaxInputBytes (core/input_limits.h) is refused before it is read; the data section is read
  // once, after the header was validated.
  static SafeTensors Load(const std::string& path);
  // The same from bytes; `origin` names the source in error messages.
  static SafeTensors Parse(const std::uint8_t* data, std::size_t size,
                           const std::string& origin = "<memory>");

  const std::map<std::string, std::string>& metadata() const { return metadata_; }
  // Metadata value, or throws when the key is absent.
  const std::string& Meta(const std::string& key) const;
  std::vector<std::string> Names() const;  // sorted
  bool Has(const std::string& name) const { return entries_.count(name) != 0; }
  const Entry& Info(const std::string& name) const;
  // The tensor as floats (converted from F16/BF16), row-major.
  std::vector<float> Floats(const std::string& name) const;
  // The same, after checking that the shape is exactly `shape`.
  std::vector<float> Floats(const std::string& name, const std::vector<std::int64_t>& shape) const;

 private:
  // The JSON header's length from the first 8 bytes, checked against `size` and the limit.
  static std::uint64_t HeaderLength(const std::uint8_t* data, std::size_t size,
                                    const std::string& origin);
  // The entries of an n-byte JSON header, validated against a data section of data_size bytes.
  static SafeTensors FromHeader(const char* json, std::size_t n, std::size_t data_size,
                                const std::string& origin);
  std::string origin_;
  std::vector<std::uint8_t> data_;  // the data section only
  std::map<std::string, Entry> entries_;
  std::map<std::string, std::string> metadata_;
};

// Collects tensors and metadata, then writes a file (to a temp file, renamed into place, so a
// failed write leaves an old file intact). Tensors are laid out in name order, 8-byte aligned
// header (padded with spaces, as the reference implementation does).
class SafeTensorsWriter {
 public:
  void SetMetadata(const std::string& key, const std::string& value) { metadata_[key] = value; }
  // Stores `data` (numel = product of shape) converted to `dtype`. Throws on a duplicate name.
  void Add(const std::string& name, const std::vector<std::int64_t>& shape, const float* data,
           TensorDType dtype = TensorDType::kF32);
  std::vector<std::uint8_t> Serialize() const;
  void Write(const std::string& path) const;

 private:
  struct Pending {
    TensorDType dtype;
    std::vector<std::int64_t> shape;
    std::vector<std::uint8_t> bytes;
  };
  std::map<std::string, Pending> tensors_;
  std::map<std::string, std::string> metadata_;
};

}  // namespace ap
