// glTF export; see gltf.h. Layout: one buffer (the GLB BIN chunk or the .gltf data: URI), one
// bufferView per accessor at a 4-byte aligned offset (the vertex attributes' with target
// ARRAY_BUFFER); animation inputs and POSITION carry min/max as the spec wants. Node order: the
// first skeleton's joints (0..J-1), the second's, then per skeleton its armature and body nodes.
#include "io/gltf.h"

#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <nlohmann/json.hpp>
#include <set>
#include <vector>

#include "core/atomic_file.h"
#include "core/error.h"
#include "core/input_limits.h"
#include "core/json_limits.h"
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

// ---- reading ----

namespace {

std::uint32_t GetU32(const std::string& b, std::size_t at) {
  std::uint32_t v = 0;
  for (int i = 0; i < 4; ++i) v |= std::uint32_t(static_cast<unsigned char>(b[at + i])) << (8 * i);
  return v;
}

// a * b, saturated (sizes beyond 2^64 are only ever compared with limits).
std::uint64_t SatMul(std::uint64_t a, std::uint64_t b) {
  return b != 0 && a > std::numeric_limits<std::uint64_t>::max() / b
             ? std::numeric_limits<std::uint64_t>::max()
             : a * b;
}

// The non-negative integer `key` of `obj` (`fallback` when absent).
std::uint64_t Count(const json& obj, const char* key, const std::string& where,
                    std::uint64_t fallback = 0) {
  const auto it = obj.find(key);
  if (it == obj.end()) return fallback;
  if (!it->is_number_unsigned() && !(it->is_number_integer() && it->get<std::int64_t>() >= 0))
    throw Error(where + ": '" + key + "' must be a non-negative integer");
  return it->get<std::uint64_t>();
}

const json& Array(const json& doc, const char* key, const std::string& where) {
  static const json kEmpty = json::array();
  const auto it = doc.find(key);
  if (it == doc.end()) return kEmpty;
  if (!it->is_array()) throw Error(where + ": '" + key + "' must be an array");
  for (const json& e : *it)
    if (!e.is_object()) throw Error(where + ": every entry of '" + key + "' must be an object");
  return *it;
}

// The bytes a buffer's source holds: the BIN chunk (buffer 0 of a .glb, without a uri; `bin`
// null for a .gltf) or the decoded length of a base64 data: URI.
std::uint64_t BufferSource(const json& buffer, std::size_t i, const std::uint64_t* bin,
                           const std::string& where) {
  const std::string w = where + ": buffer " + std::to_string(i);
  const auto uri = buffer.find("uri");
  if (uri == buffer.end()) {
    if (i != 0 || !bin) throw Error(w + " has no uri and is not a .glb's BIN chunk");
    return *bin;
  }
  if (!uri->is_string()) throw Error(w + ": 'uri' must be a string");
  const std::string& u = uri->get_ref<const std::string&>();
  const std::size_t comma = u.find(',');
  const std::string head = u.substr(0, comma);
  if (comma == std::string::npos || head.compare(0, 5, "data:") != 0 || head.size() < 12 ||
      head.compare(head.size() - 7, 7, ";base64") != 0)
    throw Error(w +
                ": only base64 data: URIs are read (the viewer page holds one file; write a "
                ".glb)");
  const std::size_t text = u.size() - comma - 1;
  std::size_t pad = 0;
  while (pad < 2 && pad < text && u[u.size() - 1 - pad] == '=') ++pad;
  const std::uint64_t whole = text / 4 * 3 - (text % 4 == 0 ? pad : 0);
  return whole + (text % 4 > 1 ? text % 4 - 1 : 0);
}

std::uint64_t ComponentBytes(const json& accessor, const std::string& where) {
  switch (Count(accessor, "componentType", where)) {
    case 5120:
    case 5121:
      return 1;
    case 5122:
    case 5123:
      return 2;
    case 5125:
    case 5126:
      return 4;
    default:
      throw Error(where + ": unknown componentType");
  }
}

std::uint64_t Components(const json& accessor, const std::string& where) {
  const auto t = accessor.find("type");
  if (t != accessor.end() && t->is_string()) {
    const std::string& s = t->get_ref<const std::string&>();
    if (s == "SCALAR") return 1;
    if (s == "VEC2") return 2;
    if (s == "VEC3") return 3;
    if (s == "VEC4" || s == "MAT2") return 4;
    if (s == "MAT3") return 9;
    if (s == "MAT4") return 16;
  }
  throw Error(where + ": 'type' must be SCALAR, VEC2, VEC3, VEC4, MAT2, MAT3 or MAT4");
}

void CheckDocument(const json& doc, const std::uint64_t* bin, const std::string& where) {
  if (!doc.is_object()) throw Error(where + ": the glTF JSON must be an object");
  std::vector<std::uint64_t> buffers;
  const json& bs = Array(doc, "buffers", where);
  for (std::size_t i = 0; i < bs.size(); ++i) {
    const std::string w = where + ": buffer " + std::to_string(i);
    const std::uint64_t length = Count(bs[i], "byteLength", w);
    CheckInputSize(w, "claims", length);
    const std::uint64_t have = BufferSource(bs[i], i, bin, where);
    if (length > have)
      throw Error(w + " claims " + std::to_string(length) + " bytes, its source holds " +
                  std::to_string(have));
    buffers.push_back(length);
  }
  std::vector<std::uint64_t> views;
  const json& vs = Array(doc, "bufferViews", where);
  for (std::size_t i = 0; i < vs.size(); ++i) {
    const std::string w = where + ": bufferView " + std::to_string(i);
    const std::uint64_t buffer = Count(vs[i], "buffer", w, buffers.size());
    if (buffer >= buffers.size()) throw Error(w + ": no such buffer");
    const std::uint64_t offset = Count(vs[i], "byteOffset", w);
    const std::uint64_t length = Count(vs[i], "byteLength", w);
    if (offset > buffers[buffer] || length > buffers[buffer] - offset)
      throw Error(w + " (bytes " + std::to_string(offset) + " + " + std::to_string(length) +
                  ") lies outside its buffer of " + std::to_string(buffers[buffer]));
    views.push_back(length);
  }
  std::uint64_t total = 0;
  const json& as = Array(doc, "accessors", where);
  for (std::size_t i = 0; i < as.size(); ++i) {
    const std::string w = where + ": accessor " + std::to_string(i);
    const std::uint64_t element = SatMul(ComponentBytes(as[i], w), Components(as[i], w));
    const std::uint64_t count = Count(as[i], "count", w);
    const std::uint64_t bytes = SatMul(count, element);
    total = bytes > std::numeric_limits<std::uint64_t>::max() - total
                ? std::numeric_limits<std::uint64_t>::max()
                : total + bytes;
    CheckInputSize(where, "the accessors need", total);
    if (!as[i].contains("bufferView")) continue;
    const std::uint64_t view = Count(as[i], "bufferView", w);
    if (view >= views.size()) throw Error(w + ": no such bufferView");
    const std::uint64_t stride = Count(vs[view], "byteStride", w, element);
    const std::uint64_t end =
        count == 0 ? 0 : Count(as[i], "byteOffset", w) + SatMul(count - 1, stride) + element;
    if (end > views[view])
      throw Error(w + " needs " + std::to_string(end) + " bytes of bufferView " +
                  std::to_string(view) + ", which holds " + std::to_string(views[view]));
  }
}

json ParseJson(const char* begin, const char* end, const std::string& where) {
  json doc = ParseJsonBounded(begin, end, where);
  if (doc.is_discarded()) throw Error(where + ": the glTF JSON does not parse");
  return doc;
}

}  // namespace

void CheckGltf(const std::string& bytes, const std::string& where) {
  CheckInputSize(where, "the file is", bytes.size());
  if (bytes.compare(0, 4, "glTF") != 0) {
    const std::size_t first = bytes.find_first_not_of(" \t\r\n");
    if (first == std::string::npos || bytes[first] != '{')
      throw Error(where + ": not a glTF file (neither a .glb's 'glTF' magic nor .gltf JSON)");
    CheckDocument(ParseJson(bytes.data(), bytes.data() + bytes.size(), where), nullptr, where);
    return;
  }
  if (bytes.size() < 20) throw Error(where + ": truncated .glb header");
  if (GetU32(bytes, 4) != 2) throw Error(where + ": not a glTF 2.0 .glb");
  if (GetU32(bytes, 8) != bytes.size())
    throw Error(where + ": the .glb header says " + std::to_string(GetU32(bytes, 8)) +
                " bytes, the file has " + std::to_string(bytes.size()));
  // Chunks: JSON first, then an optional BIN; each inside the file.
  std::size_t at = 12, json_begin = 0, json_size = 0;
  std::uint64_t bin = 0;
  bool has_bin = false;
  for (int c = 0; c < 2 && at + 8 <= bytes.size(); ++c) {
    const std::uint64_t length = GetU32(bytes, at), type = GetU32(bytes, at + 4);
    if (length > bytes.size() - at - 8)
      throw Error(where + ": a .glb chunk of " + std::to_string(length) +
                  " bytes lies outside the file");
    if (type != (c == 0 ? kChunkJson : kChunkBin))
      throw Error(where + (c == 0 ? ": the first .glb chunk is not JSON"
                                  : ": the second .glb chunk is not BIN"));
    if (c == 0) {
      json_begin = at + 8;
      json_size = static_cast<std::size_t>(length);
    } else {
      bin = length;
      has_bin = true;
    }
    at += 8 + static_cast<std::size_t>(length);
  }
  const char* text = bytes.data() + json_begin;
  CheckDocument(ParseJson(text, text + json_size, where), has_bin ? &bin : nullptr, where);
}

std::string ReadGltfFile(const std::string& path) {
  CheckFileSize(path);
  const std::string bytes = ReadFile(path);
  CheckGltf(bytes, path);
  return bytes;
}

}  // namespace ap
