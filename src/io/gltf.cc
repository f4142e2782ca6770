// glTF export; see gltf.h. Layout: one buffer (the GLB BIN chunk or the .gltf data: URI), one
// bufferView per accessor at a 4-byte aligned offset (the vertex attributes' with target
// ARRAY_BUFFER); animation inputs and POSITION carry min/max as the spec wants. Node order: the
// first skeleton's joints (0..J-1), the second's, then per skeleton its armature and body nodes.
#include "io/gltf.h"

#include <cmath>
#include <cstdint>
#include <cstring>
#include <nlohmann/json.hpp>
#include <set>
#include <vector>

#include "core/atomic_file.h"
#include "core/error.h"
#include "core/rotation.h"
#include "io/export.h"

namespace ap {
namespace {

using nlohmann::json;

constexpr std::uint32_t kGlbMagic = 0x46546C67;  // "glTF"
constexpr std::uint32_t kChunkJson = 0x4E4F534A;
constexpr std::uint32_t kChunkBin = 0x004E4942;
constexpr int kUnsignedShort = 5123;  // componentType
constexpr int kFloat = 5126;
constexpr int kArrayBuffer = 34962;  // bufferView target of vertex attributes
constexpr int kMaxJoints = 65536;    // JOINTS_0 holds unsigned shorts

void PutU32(std::string* out, std::uint32_t v) {
  for (int i = 0; i < 4; ++i) out->push_back(static_cast<char>((v >> (8 * i)) & 0xFF));
}

void PutF32(std::string* out, float f) {
  std::uint32_t u;
  std::memcpy(&u, &f, 4);
  PutU32(out, u);
}

// The document's text; names that are not UTF-8 (a BVH's joint names can be any bytes) are an
// ap::Error.
std::string Dump(const json& doc) {
  try {
    return doc.dump();
  } catch (const json::type_error& e) {
    throw Error(std::string("glTF export: names must be UTF-8 text (") + e.what() + ")");
  }
}

class GltfBuilder {
 public:
  // Adds a float accessor of `type` (SCALAR, VEC3, VEC4, MAT4: `components` floats an element);
  // returns its index.
  int AddFloats(const std::vector<float>& values, const char* type, int components,
                bool with_min_max, int target = 0) {
    std::string bytes;
    for (float v : values) PutF32(&bytes, v);
    json acc =
        View(bytes, kFloat, values.size() / static_cast<std::size_t>(components), type, target);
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

  // Adds a VEC4 unsigned-short vertex attribute (JOINTS_0); returns its index.
  int AddJoints(const std::vector<std::uint16_t>& values) {
    std::string bytes;
    for (std::uint16_t v : values) {
      bytes.push_back(static_cast<char>(v & 0xFF));
      bytes.push_back(static_cast<char>(v >> 8));
    }
    accessors_.push_back(View(bytes, kUnsignedShort, values.size() / 4, "VEC4", kArrayBuffer));
    return static_cast<int>(accessors_.size()) - 1;
  }

  std::string Glb(json doc) const {
    doc["buffers"] = json::array({{{"byteLength", bin_.size()}}});
    doc["bufferViews"] = views_;
    doc["accessors"] = accessors_;
    std::string text = Dump(doc);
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

  std::string Gltf(json doc) const {
    doc["buffers"] =
        json::array({{{"byteLength", bin_.size()},
                      {"uri", "data:application/octet-stream;base64," + Base64(bin_)}}});
    doc["bufferViews"] = views_;
    doc["accessors"] = accessors_;
    return Dump(doc) + "\n";
  }

 private:
  // Appends `bytes` as a new bufferView and returns an accessor of it (without min/max).
  json View(const std::string& bytes, int component, std::size_t count, const char* type,
            int target) {
    while (bin_.size() % 4 != 0) bin_.push_back('\0');
    json view = {{"buffer", 0}, {"byteOffset", bin_.size()}, {"byteLength", bytes.size()}};
    if (target != 0) view["target"] = target;
    bin_ += bytes;
    views_.push_back(std::move(view));
    return {{"bufferView", views_.size() - 1},
            {"componentType", component},
            {"count", count},
            {"type", type}};
  }

  std::string bin_;
  json views_ = json::array();
  json accessors_ = json::array();
};

std::vector<float> Floats(const Vec3& v) {
  return {static_cast<float>(v.x()), static_cast<float>(v.y()), static_cast<float>(v.z())};
}

// One skeleton of the document: its motion, name prefix, root shift and first node index.
struct Part {
  const Motion* motion;
  std::string prefix;
  Vec3 root_offset;
  int base;
};

// Adds the joint nodes of one skeleton (indices base..base+J-1) and its animation channels.
void AddJoints(const Part& part, GltfBuilder* b, json* nodes, json* channels, json* samplers) {
  const Motion& m = *part.motion;
  const int J = m.num_joints();
  const std::size_t N = m.num_frames;
  for (int j = 0; j < J; ++j) {
    json node = {{"name", part.prefix + m.skeleton.names[j]}};
    const Vec3 t = j == 0 ? Vec3(m.skeleton.offsets[0] + part.root_offset) : m.skeleton.offsets[j];
    node["translation"] = Floats(t);
    std::vector<int> children;
    for (int c = j + 1; c < J; ++c)
      if (m.skeleton.parents[c] == j) children.push_back(part.base + c);
    if (!children.empty()) node["children"] = children;
    nodes->push_back(std::move(node));
  }

  const double fps = WholeFrameRate(m.fps);
  std::vector<float> times(N);
  for (std::size_t k = 0; k < N; ++k) times[k] = static_cast<float>(static_cast<double>(k) / fps);
  const int input = b->AddFloats(times, "SCALAR", 1, /*with_min_max=*/true);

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
    add_channel(part.base + j, "rotation", b->AddFloats(q, "VEC4", 4, false));

    // Translations: always the root's; another joint's only when a frame moves it off its offset.
    bool animated = j == 0;
    for (std::size_t k = 0; k < N && !animated; ++k)
      animated = (m.translations[k * J + j] - m.skeleton.offsets[j]).norm() > 1e-9;
    if (!animated) continue;
    std::vector<float> t(N * 3);
    for (std::size_t k = 0; k < N; ++k) {
      const Vec3 v = m.translations[k * J + j] + (j == 0 ? part.root_offset : Vec3::Zero());
      for (int c = 0; c < 3; ++c) t[3 * k + c] = static_cast<float>(v[c]);
    }
    add_channel(part.base + j, "translation", b->AddFloats(t, "VEC3", 3, false));
  }
}

// The vertices of a skeleton's body (non-indexed triangles, flat normals).
struct Body {
  std::vector<float> positions, normals, weights;
  std::vector<std::uint16_t> joints;

  void Triangle(int joint, const Vec3& p0, const Vec3& p1, const Vec3& p2) {
    const Vec3 n = (p1 - p0).cross(p2 - p0).normalized();
    for (const Vec3* p : {&p0, &p1, &p2}) {
      for (int c = 0; c < 3; ++c) {
        positions.push_back(static_cast<float>((*p)[c]));
        normals.push_back(static_cast<float>(n[c]));
      }
      joints.insert(joints.end(), {static_cast<std::uint16_t>(joint), 0, 0, 0});
      weights.insert(weights.end(), {1.0f, 0.0f, 0.0f, 0.0f});
    }
  }
};

// A tapered square prism along every bone of the rest pose `rest` (world positions), parent to
// child (half-widths 10% and 5% of the length), bound to the parent; bones under 0.1 mm (file
// units) have none. Faces are counter-clockwise seen from outside.
Body MakeBody(const Skeleton& s, const std::vector<Vec3>& rest) {
  Body body;
  for (int j = 1; j < s.size(); ++j) {
    const int p = s.parents[j];
    const Vec3 axis = rest[j] - rest[p];
    const double len = axis.norm();
    if (len < 1e-4) continue;
    const Vec3 d = axis / len;
    int least;  // the world axis least along the bone, to build a frame (u, v, d)
    d.cwiseAbs().minCoeff(&least);
    const Vec3 u = d.cross(Vec3::Unit(least)).normalized(), v = d.cross(u);
    const Vec3 sides[4] = {u, v, -u, -v};
    Vec3 base[4], tip[4];
    for (int c = 0; c < 4; ++c) {
      base[c] = rest[p] + 0.10 * len * sides[c];
      tip[c] = rest[j] + 0.05 * len * sides[c];
    }
    for (int c = 0; c < 4; ++c) {
      const int n = (c + 1) % 4;
      body.Triangle(p, base[c], base[n], tip[n]);
      body.Triangle(p, base[c], tip[n], tip[c]);
    }
    body.Triangle(p, base[0], base[2], base[1]);
    body.Triangle(p, base[0], base[3], base[2]);
    body.Triangle(p, tip[0], tip[1], tip[2]);
    body.Triangle(p, tip[0], tip[2], tip[3]);
  }
  return body;
}

// Adds one skeleton's armature node (parent of its root joint), its skin and, when it has bones,
// its body mesh and mesh node; their nodes go into `roots`.
void AddArmature(const Part& part, GltfBuilder* b, json* nodes, json* skins, json* meshes,
                 std::vector<int>* roots) {
  const Skeleton& s = part.motion->skeleton;
  const int J = s.size();
  std::vector<Vec3> rest = s.RestPositions();
  for (Vec3& r : rest) r += part.root_offset;
  std::vector<int> joints(J);
  std::vector<float> inverse_binds;  // column-major translations by -rest
  for (int j = 0; j < J; ++j) {
    joints[j] = part.base + j;
    const Vec3 t = -rest[j];
    inverse_binds.insert(inverse_binds.end(),
                         {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, static_cast<float>(t.x()),
                          static_cast<float>(t.y()), static_cast<float>(t.z()), 1});
  }
  const int skin = static_cast<int>(skins->size());
  skins->push_back({{"name", part.prefix + "skeleton"},
                    {"joints", joints},
                    {"skeleton", part.base},
                    {"inverseBindMatrices", b->AddFloats(inverse_binds, "MAT4", 16, false)}});
  roots->push_back(static_cast<int>(nodes->size()));
  nodes->push_back({{"name", part.prefix + "skeleton"}, {"children", json::array({part.base})}});

  const Body body = MakeBody(s, rest);
  if (body.positions.empty()) return;
  const json attributes = {
      {"POSITION", b->AddFloats(body.positions, "VEC3", 3, true, kArrayBuffer)},
      {"NORMAL", b->AddFloats(body.normals, "VEC3", 3, false, kArrayBuffer)},
      {"JOINTS_0", b->AddJoints(body.joints)},
      {"WEIGHTS_0", b->AddFloats(body.weights, "VEC4", 4, false, kArrayBuffer)}};
  roots->push_back(static_cast<int>(nodes->size()));
  nodes->push_back({{"name", part.prefix + "body"}, {"mesh", meshes->size()}, {"skin", skin}});
  meshes->push_back({{"name", part.prefix + "body"},
                     {"primitives", json::array({{{"attributes", attributes}}})}});
}

json BuildDocument(const Motion& motion, const GltfOptions& o, GltfBuilder* b) {
  CheckMotion(motion, "glTF export");
  std::vector<Part> parts = {{&motion, "", Vec3::Zero(), 0}};
  if (o.second) {
    CheckMotion(*o.second, "glTF export (second motion)");
    if (!o.second_offset.allFinite()) throw Error("glTF export: second_offset is not finite");
    std::set<std::string> names(motion.skeleton.names.begin(), motion.skeleton.names.end());
    for (const std::string& n : o.second->skeleton.names)
      if (names.count(o.second_prefix + n))
        throw Error("glTF export: node name '" + o.second_prefix + n +
                    "' is in both skeletons (choose another second_prefix)");
    parts.push_back({o.second, o.second_prefix, o.second_offset, motion.num_joints()});
  }
  json nodes = json::array(), channels = json::array(), samplers = json::array();
  json skins = json::array(), meshes = json::array();
  for (const Part& p : parts) {
    if (p.motion->num_joints() > kMaxJoints)
      throw Error("glTF export: " + std::to_string(p.motion->num_joints()) + " joints; at most " +
                  std::to_string(kMaxJoints) + " fit a skin");
    AddJoints(p, b, &nodes, &channels, &samplers);
  }
  std::vector<int> roots;
  for (const Part& p : parts) AddArmature(p, b, &nodes, &skins, &meshes, &roots);

  const json extras = {{"fps", WholeFrameRate(motion.fps)}, {"frames", motion.num_frames}};
  json doc;
  doc["asset"] = {{"version", "2.0"}, {"generator", "avatarposer"}};
  doc["scene"] = 0;
  doc["scenes"] = json::array({{{"name", o.scene_name}, {"nodes", roots}, {"extras", extras}}});
  doc["nodes"] = std::move(nodes);
  doc["skins"] = std::move(skins);
  if (!meshes.empty()) doc["meshes"] = std::move(meshes);
  doc["animations"] =
      json::array({{{"name", o.animation_name}, {"channels", channels}, {"samplers", samplers}}});
  doc["extras"] = extras;
  return doc;
}

}  // namespace

std::string FormatGlb(const Motion& motion, const GltfOptions& options) {
  GltfBuilder b;
  json doc = BuildDocument(motion, options, &b);
  return b.Glb(std::move(doc));
}

std::string FormatGltf(const Motion& motion, const GltfOptions& options) {
  GltfBuilder b;
  json doc = BuildDocument(motion, options, &b);
  return b.Gltf(std::move(doc));
}

void WriteGltf(const std::string& path, const Motion& motion, const GltfOptions& options) {
  const std::string ext = FileExtension(path);
  std::string bytes;
  try {
    if (ext == ".glb")
      bytes = FormatGlb(motion, options);
    else if (ext == ".gltf")
      bytes = FormatGltf(motion, options);
    else
      throw Error("glTF export: unknown extension '" + ext + "' (want .glb or .gltf)");
  } catch (const Error& e) {
    throw Error(path + ": " + e.what());
  }
  WriteFileAtomic(path, bytes);
}

}  // namespace ap
