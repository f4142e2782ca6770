// glTF binary export; see gltf.h. Layout: one buffer (the GLB BIN chunk), one bufferView per
// accessor (all float32, so 4-byte aligned), animation inputs carry min/max as the spec wants.
#include "core/gltf.h"

#include <cmath>
#include <cstdint>
#include <cstring>
#include <nlohmann/json.hpp>
#include <set>
#include <vector>

#include "core/atomic_file.h"
#include "core/error.h"
#include "core/export.h"
#include "core/rotation.h"

namespace ap {
namespace {

using nlohmann::json;

constexpr std::uint32_t kGlbMagic = 0x46546C67;  // "glTF"
constexpr std::uint32_t kChunkJson = 0x4E4F534A;
constexpr std::uint32_t kChunkBin = 0x004E4942;
constexpr int kFloat = 5126;  // componentType FLOAT

void PutU32(std::string* out, std::uint32_t v) {
  for (int i = 0; i < 4; ++i) out->push_back(static_cast<char>((v >> (8 * i)) & 0xFF));
}

void PutF32(std::string* out, float f) {
  std::uint32_t u;
  std::memcpy(&u, &f, 4);
  PutU32(out, u);
}

class GlbBuilder {
 public:
  // Adds a float accessor of `count` elements of `type` (SCALAR, VEC3, VEC4); returns its index.
  int AddAccessor(const std::vector<float>& values, const char* type, int components,
                  bool with_min_max) {
    const std::size_t offset = bin_.size();
    for (float v : values) PutF32(&bin_, v);
    const int view = static_cast<int>(views_.size());
    views_.push_back({{"buffer", 0}, {"byteOffset", offset}, {"byteLength", values.size() * 4}});
    json acc = {{"bufferView", view},
                {"componentType", kFloat},
                {"count", values.size() / static_cast<std::size_t>(components)},
                {"type", type}};
    if (with_min_max) {
      std::vector<float> lo(components, INFINITY), hi(components, -INFINITY);
      for (std::size_t i = 0; i < values.size(); ++i) {
        const std::size_t c = i % static_cast<std::size_t>(components);
        lo[c] = std::min(lo[c], values[i]);
        hi[c] = std::max(hi[c], values[i]);
      }
      acc["min"] = lo;
      acc["max"] = hi;
    }
    accessors_.push_back(std::move(acc));
    return static_cast<int>(accessors_.size()) - 1;
  }

  std::string Finish(json doc) const {
    doc["buffers"] = json::array({{{"byteLength", bin_.size()}}});
    doc["bufferViews"] = views_;
    doc["accessors"] = accessors_;
    std::string text = doc.dump();
    while (text.size() % 4 != 0) text.push_back(' ');
    std::string bin = bin_;
    while (bin.size() % 4 != 0) bin.push_back('\0');
    std::string out;
    const std::size_t total = 12 + 8 + text.size() + 8 + bin.size();
    if (total > 0xFFFFFFFFull) throw Error("glTF export: the file would exceed 4 GiB");
    out.reserve(total);
    PutU32(&out, kGlbMagic);
    PutU32(&out, 2);
    PutU32(&out, static_cast<std::uint32_t>(total));
    PutU32(&out, static_cast<std::uint32_t>(text.size()));
    PutU32(&out, kChunkJson);
    out += text;
    PutU32(&out, static_cast<std::uint32_t>(bin.size()));
    PutU32(&out, kChunkBin);
    out += bin;
    return out;
  }

 private:
  std::string bin_;
  json views_ = json::array();
  json accessors_ = json::array();
};

std::vector<float> Floats(const Vec3& v) {
  return {static_cast<float>(v.x()), static_cast<float>(v.y()), static_cast<float>(v.z())};
}

// Adds the nodes of one skeleton (indices base..base+J-1) and its animation channels.
void AddSkeleton(const Motion& m, const std::string& prefix, const Vec3& root_offset, int base,
                 GlbBuilder* b, json* nodes, json* channels, json* samplers) {
  const int J = m.num_joints();
  const std::size_t N = m.num_frames;
  for (int j = 0; j < J; ++j) {
    json node = {{"name", prefix + m.skeleton.names[j]}};
    const Vec3 t = j == 0 ? Vec3(m.skeleton.offsets[0] + root_offset) : m.skeleton.offsets[j];
    node["translation"] = Floats(t);
    std::vector<int> children;
    for (int c = j + 1; c < J; ++c)
      if (m.skeleton.parents[c] == j) children.push_back(base + c);
    if (!children.empty()) node["children"] = children;
    nodes->push_back(std::move(node));
  }

  std::vector<float> times(N);
  for (std::size_t k = 0; k < N; ++k) times[k] = static_cast<float>(static_cast<double>(k) / m.fps);
  const int input = b->AddAccessor(times, "SCALAR", 1, /*with_min_max=*/true);

  auto add_channel = [&](int node, const char* path, int output) {
    const int sampler = static_cast<int>(samplers->size());
    samplers->push_back({{"input", input}, {"output", output}, {"interpolation", "LINEAR"}});
    channels->push_back({{"sampler", sampler}, {"target", {{"node", node}, {"path", path}}}});
  };

  for (int j = 0; j < J; ++j) {
    // Rotations, each key on the hemisphere of the previous one so that component-wise
    // interpolation (Blender's f-curves) takes the short way too.
    std::vector<float> q(N * 4);
    Quat prev = Quat::Identity();
    for (std::size_t k = 0; k < N; ++k) {
      Quat r = MatrixToQuaternion(m.rotations[k * J + j]);
      if (k > 0 && r.coeffs().dot(prev.coeffs()) < 0) r.coeffs() = -r.coeffs();
      prev = r;
      q[4 * k + 0] = static_cast<float>(r.x());
      q[4 * k + 1] = static_cast<float>(r.y());
      q[4 * k + 2] = static_cast<float>(r.z());
      q[4 * k + 3] = static_cast<float>(r.w());
    }
    add_channel(base + j, "rotation", b->AddAccessor(q, "VEC4", 4, false));

    // Translations: always the root's; another joint's only when a frame moves it off its offset.
    bool animated = j == 0;
    for (std::size_t k = 0; k < N && !animated; ++k)
      animated = (m.translations[k * J + j] - m.skeleton.offsets[j]).norm() > 1e-9;
    if (!animated) continue;
    std::vector<float> t(N * 3);
    for (std::size_t k = 0; k < N; ++k) {
      const Vec3 v = m.translations[k * J + j] + (j == 0 ? root_offset : Vec3::Zero());
      for (int c = 0; c < 3; ++c) t[3 * k + c] = static_cast<float>(v[c]);
    }
    add_channel(base + j, "translation", b->AddAccessor(t, "VEC3", 3, false));
  }
}

}  // namespace

std::string FormatGlb(const Motion& motion, const GlbOptions& o) {
  CheckMotion(motion, "glTF export");
  if (o.second) {
    CheckMotion(*o.second, "glTF export (second motion)");
    if (!o.second_offset.allFinite()) throw Error("glTF export: second_offset is not finite");
    std::set<std::string> names(motion.skeleton.names.begin(), motion.skeleton.names.end());
    for (const std::string& n : o.second->skeleton.names)
      if (names.count(o.second_prefix + n))
        throw Error("glTF export: node name '" + o.second_prefix + n +
                    "' is in both skeletons (choose another second_prefix)");
  }
  GlbBuilder b;
  json nodes = json::array(), channels = json::array(), samplers = json::array();
  AddSkeleton(motion, "", Vec3::Zero(), 0, &b, &nodes, &channels, &samplers);
  std::vector<int> roots = {0};
  if (o.second) {
    roots.push_back(motion.num_joints());
    AddSkeleton(*o.second, o.second_prefix, o.second_offset, motion.num_joints(), &b, &nodes,
                &channels, &samplers);
  }
  json doc;
  doc["asset"] = {{"version", "2.0"}, {"generator", "avatarposer"}};
  doc["scene"] = 0;
  doc["scenes"] = json::array({{{"name", o.scene_name}, {"nodes", roots}}});
  doc["nodes"] = std::move(nodes);
  doc["animations"] =
      json::array({{{"name", o.animation_name}, {"channels", channels}, {"samplers", samplers}}});
  doc["extras"] = {{"fps", motion.fps}, {"frames", motion.num_frames}};
  return b.Finish(std::move(doc));
}

void WriteGlb(const std::string& path, const Motion& motion, const GlbOptions& options) {
  std::string bytes;
  try {
    bytes = FormatGlb(motion, options);
  } catch (const Error& e) {
    throw Error(path + ": " + e.what());
  }
  WriteFileAtomic(path, bytes);
}

}  // namespace ap
