// BVH motion files: a fast, strict reader (any channel order, 0-6 channels on any joint, End
// Sites, frame-rate override, unit scale) and an atomic writer, from a BvhFile (the layout as
// read) or from a plain Motion (6 channels on the root, 3 rotation channels elsewhere).
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "core/motion.h"
#include "core/rotation.h"

namespace ap {

// One BVH channel. Rotation channels are in degrees, applied in the listed order as intrinsic
// rotations (Zrotation Xrotation Yrotation -> R = Rz * Rx * Ry). Position channels replace the
// matching component of the joint's OFFSET as its per-frame local translation.
enum class BvhChannel : std::uint8_t {
  kXposition,
  kYposition,
  kZposition,
  kXrotation,
  kYrotation,
  kZrotation,
};
// "Xposition", ...; the parser accepts any letter case.
const char* BvhChannelName(BvhChannel c);
inline bool IsPositionChannel(BvhChannel c) { return c <= BvhChannel::kZposition; }
// 0, 1 or 2 for X, Y, Z.
inline int ChannelAxis(BvhChannel c) { return static_cast<int>(c) % 3; }

// What a BVH joint has beyond the skeleton: its channels in file order and its End Site.
struct BvhJoint {
  std::vector<BvhChannel> channels;
  bool has_end_site = false;
  Vec3 end_site = Vec3::Zero();  // End Site OFFSET (scaled like all offsets)
};

// A parsed BVH file. `motion` is what everybody else uses (skeleton offsets = OFFSET, per-frame
// local rotations and translations, fps); `joints` (parallel to motion.skeleton) and the header
// frame time are what is needed to write the file back.
struct BvhFile {
  Motion motion;
  std::vector<BvhJoint> joints;
  double header_frame_time = 0.0;  // "Frame Time:" as written in the file, seconds
  int num_channels() const;        // values per frame line
};

// Limits a file must keep, checked before anything is allocated from it: real rigs have tens
// to a few hundred joints nested a few tens deep, frame rates of 1 to a few hundred Hz, offsets
// and positions within kilometres in any unit.
constexpr int kBvhMaxJoints = 1024;
constexpr int kBvhMaxDepth = 256;
constexpr double kBvhMinFrameTime = 1e-5, kBvhMaxFrameTime = 60;  // seconds
constexpr double kBvhMaxCoordinate =
    1e7;  // |OFFSET|, |End Site| and |position channel|, file units
// Frames x joints may be at most this many times the motion section's size in bytes (plus
// 1e5): a hierarchy of many joints without channels cannot make a small file take gigabytes.
constexpr std::uint64_t kBvhMaxJointFramesPerByte = 4;

struct BvhReadOptions {
  // > 0: use this frame rate instead of the header's (the CMU salsa takes say 120 Hz, are 60).
  double fps_override = 0.0;
  // Multiplies every OFFSET, End Site and position channel (0.01: centimetres to metres).
  double scale = 1.0;
};

// Parses BVH text held in memory. `source` names it in error messages ("source:line: ...").
// Throws ap::Error on any malformed input; never reads out of bounds.
BvhFile ParseBvh(std::string_view text, const std::string& source = "<memory>",
                 const BvhReadOptions& options = {});
// Reads a whole file in one go and parses it.
BvhFile ReadBvh(const std::string& path, const BvhReadOptions& options = {});
// ReadBvh(path, options).motion.
Motion ReadBvhMotion(const std::string& path, const BvhReadOptions& options = {});

// A length unit a BVH file may be in. "cmu-asf" is the cgspeed CMU conversion's unit (the ASF
// length unit: 1/0.45 inch).
struct BvhUnit {
  const char* name;  // "m", "cm", "mm", "inch" or "cmu-asf"
  double metres;     // per file unit
};
// The size of the file's rest body in file units: the largest extent of its joints and End
// Sites (height for an A- or I-pose, arm span for a T-pose; both about a body height), a
// reference root (Skeleton::HasReferenceRoot) left out.
double BvhRestExtent(const BvhFile& bvh);
// The unit that makes the rest body closest to 1.7 m (in log scale), for files that do not say.
BvhUnit GuessBvhUnit(const BvhFile& bvh);

// Which joints get position channels when writing a plain Motion.
enum class BvhPositionChannels {
  kRootOnly,  // only the root; other joints' translations are taken to equal their offsets
  kAnimated,  // the root and every joint whose translation differs from its offset in a frame
  kAll,       // every joint
};

struct BvhWriteOptions {
  // Rotation order of the 3 rotation channels written for a plain Motion.
  EulerOrder order;  // default ZXY
  BvhPositionChannels positions = BvhPositionChannels::kAnimated;
  // Seconds per frame; 0: 1 / motion.fps.
  double frame_time = 0.0;
  // Significant digits of every number (%.<precision>g); 6 keeps files compact, 17 is exact.
  int precision = 6;
  // Multiplies offsets, End Sites and positions on the way out (100: metres to centimetres).
  double scale = 1.0;
};

// BVH text for a file with the given layout (bvh.joints), angles from bvh.motion.
std::string FormatBvh(const BvhFile& bvh, const BvhWriteOptions& options = {});
// BVH text for a plain Motion; leaf joints get an End Site at OFFSET 0 0 0.
std::string FormatBvh(const Motion& motion, const BvhWriteOptions& options = {});
// Atomic writes (temporary file in the same folder, then rename): a failed write leaves an
// existing file untouched. Throw ap::Error naming the path.
void WriteBvh(const std::string& path, const BvhFile& bvh, const BvhWriteOptions& options = {});
void WriteBvh(const std::string& path, const Motion& motion, const BvhWriteOptions& options = {});

// A plain Motion's BVH written as its frames come, for takes too long to hold in memory (`run`):
//   BvhStreamWriter w(path, skeleton, fps, options); w.Append(frames); ...; w.Commit();
// gives the bytes of WriteBvh(path, <all the frames>, options). The frame lines go to a
// temporary file beside the target, unlinked as soon as it is made (nothing is left behind, not
// even by a killed process); Commit writes the header with the final frame count and copies the
// frames after it through an AtomicFile. Until Commit an existing file is untouched, and
// destroying the writer without Commit (an exception on the way) discards everything. The
// channels are fixed before the first frame, so options.positions must be kRootOnly or kAll
// (kAnimated needs every frame first). Errors are ap::Error naming the path.
class BvhStreamWriter {
 public:
  // Checks the skeleton, the frame rate and the options, and that `path` can be written.
  BvhStreamWriter(const std::string& path, const Skeleton& skeleton, double fps,
                  const BvhWriteOptions& options = {});
  ~BvhStreamWriter();
  BvhStreamWriter(const BvhStreamWriter&) = delete;
  BvhStreamWriter& operator=(const BvhStreamWriter&) = delete;

  // Appends every frame of `frames`, a motion on the constructor's skeleton.
  void Append(const Motion& frames);
  std::size_t num_frames() const;
  // Writes the file and replaces the target.
  void Commit();

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace ap
