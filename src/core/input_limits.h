// The memory bound of every input container (.npz, .npy, .glb / .gltf, .safetensors, the .apds
// header): a size that a file states or occupies is checked against a limit before anything is
// allocated or inflated for it (docs/formats.md, "Input limits").
#pragma once

#include <cstdint>
#include <string>

namespace ap {

// The most one input file may bring into memory: an .npz's members inflated (the total of those
// read), an .npy, a .glb or .gltf for the viewer, a weights file. AMASS sequences are under
// 100 MB, SMPL models about 170 MB, the paper's weights 17 MB.
inline constexpr std::uint64_t kMaxInputBytes = std::uint64_t(512) << 20;

// Throws ap::Error "WHERE: WHAT N bytes (M MiB), more than the limit of L MiB" when `claimed`
// exceeds `limit`; WHAT says what claims it ("the member inflates to", "the file is").
void CheckInputSize(const std::string& where, const std::string& what, std::uint64_t claimed,
                    std::uint64_t limit = kMaxInputBytes);

// The size of the file at `path`, checked by CheckInputSize before the file is read (0 for a
// pipe or a device, whose size is not known in advance). Throws ap::Error when it cannot be
// opened.
std::uint64_t CheckFileSize(const std::string& path, std::uint64_t limit = kMaxInputBytes);

}  // namespace ap
