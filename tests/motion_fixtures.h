// Test helpers shared by the core, offline and tool tests: those of file_fixtures.h (a
// temporary folder, a file's bytes), base64 decoding, a synthetic SMPL-22 walk, random SMPL-22
// motions, an SMPL take on a body of another shape, and AMASS .npz archives written member by
// member (poses, trans, betas, gender, mocap_framerate, dmpls, as AMASS distributes them),
// independently of the project's AMASS export.
#pragma once

#include <cmath>
#include <cstddef>
#include <fstream>
#include <random>
#include <string>
#include <vector>

#include "core/motion.h"
#include "core/rotation.h"
#include "core/skeleton.h"
#include "file_fixtures.h"
#include "io/npy.h"

namespace ap::test {

// The bytes of base64 text (RFC 4648; characters outside the alphabet, such as newlines and '='
// padding, are skipped).
inline std::string DecodeBase64(const std::string& text) {
  std::string bytes;
  unsigned acc = 0;
  int bits = 0;
  for (char c : text) {
    int v = -1;
    if (c >= 'A' && c <= 'Z') v = c - 'A';
    if (c >= 'a' && c <= 'z') v = c - 'a' + 26;
    if (c >= '0' && c <= '9') v = c - '0' + 52;
    if (c == '+') v = 62;
    if (c == '/') v = 63;
    if (v < 0) continue;
    acc = (acc << 6) | static_cast<unsigned>(v);
    bits += 6;
    if (bits >= 8) {
      bits -= 8;
      bytes.push_back(static_cast<char>((acc >> bits) & 0xFF));
    }
  }
  return bytes;
}

// The bytes of a binary fuzz seed kept as base64 text (fuzz/seeds/npy/NAME.b64, decoded by
// `make fuzz` too), written to `dir`/NAME; returns that path.
inline std::string DecodedSeed(const std::string& name, const TempDir& dir) {
  const std::string path = dir / name;
  std::ofstream(path, std::ios::binary)
      << DecodeBase64(Slurp(std::string(AP_SOURCE_DIR) + "/fuzz/seeds/npy/" + name + ".b64"));
  return path;
}

// The world position of every joint in every frame of a motion (frame-major).
inline std::vector<Vec3> JointPositions(const Motion& m) {
  std::vector<Vec3> p;
  m.GlobalPose(nullptr, &p);
  return p;
}

// SMPL-22 standing in its rest pose for `frames` frames at `fps`: identity rotations, every
// translation the skeleton's offset (the root at its rest position).
inline Motion RestMotion(std::size_t frames, double fps = 60) {
  Motion m;
  m.skeleton = Smpl22();
  m.fps = fps;
  m.num_frames = frames;
  m.rotations.assign(frames * smpl::kNumJoints, Mat3::Identity());
  for (std::size_t f = 0; f < frames; ++f)
    m.translations.insert(m.translations.end(), m.skeleton.offsets.begin(),
                          m.skeleton.offsets.end());
  return m;
}

// A synthetic SMPL-22 walk, `frames` frames at `fps`, its clock starting at `phase` s: the root
// walks forward on a curve (the heading turns, offset by `phase` too) and bobs, the legs and arms
// swing, a knee and an elbow bend, the head nods.
inline Motion Walk(std::size_t frames, double fps = 60, double phase = 0) {
  constexpr int J = smpl::kNumJoints;
  Motion m;
  m.skeleton = Smpl22();
  m.fps = fps;
  m.num_frames = frames;
  m.rotations.assign(frames * J, Mat3::Identity());
  m.translations.resize(frames * J);
  for (std::size_t f = 0; f < frames; ++f) {
    const double t = static_cast<double>(f) / fps + phase;
    for (int j = 1; j < J; ++j) m.translations[f * J + j] = m.skeleton.offsets[j];
    m.translations[f * J] = Vec3(std::sin(0.5 * t), 0.9 + 0.03 * std::sin(4 * t), t);
    Mat3* r = &m.rotations[f * J];
    r[smpl::kPelvis] = AxisRotation(1, 0.4 * t + phase);
    r[smpl::kLeftHip] = AxisRotation(0, 0.5 * std::sin(2 * t));
    r[smpl::kRightHip] = AxisRotation(0, -0.5 * std::sin(2 * t));
    r[smpl::kLeftKnee] = AxisRotation(0, 0.6 + 0.5 * std::sin(2 * t + 1));
    r[smpl::kLeftShoulder] = AxisRotation(2, -1.1) * AxisRotation(1, 0.4 * std::sin(2 * t));
    r[smpl::kRightShoulder] = AxisRotation(2, 1.1) * AxisRotation(1, 0.4 * std::sin(2 * t));
    r[smpl::kLeftElbow] = AxisRotation(1, -0.5 - 0.3 * std::sin(3 * t));
    r[smpl::kHead] = AxisRotation(0, 0.3 * std::sin(1.3 * t)) * AxisRotation(1, std::sin(t));
  }
  return m;
}

// An SMPL-22 motion with random joint rotations and a moving root, `frames` frames at `fps`.
inline Motion RandomSmplMotion(std::size_t frames, double fps, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  Motion m;
  m.skeleton = Smpl22();
  m.fps = fps;
  m.num_frames = frames;
  const int J = m.num_joints();
  for (std::size_t f = 0; f < frames; ++f)
    for (int j = 0; j < J; ++j) {
      m.rotations.push_back(AxisAngleToMatrix(Vec3(u(rng), u(rng), u(rng))));
      m.translations.push_back(
          j == 0 ? Vec3(0.3 * u(rng), 0.9 + 0.1 * u(rng), 0.01 * static_cast<double>(f))
                 : m.skeleton.offsets[j]);
    }
  return m;
}

// An SMPL-22 take of known, smooth rotations on a body of another shape: every joint turns about
// all three of its axes (twists included) around a pose of its own (the spine's less), the knees
// and elbows bend about SMPL's hinges, every bone is 0.8-1.25 times SMPL's length and turned by up
// to `bone_turn_deg` (as body shapes differ), and the root walks, turns and sways. With
// `straight_arms` the elbows stay straight (identity) all through.
inline Motion ShapedSmplTake(std::size_t frames, double fps, unsigned seed,
                             double bone_turn_deg = 0, bool straight_arms = false) {
  constexpr int J = smpl::kNumJoints;
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  auto random_vec = [&] { return Vec3(u(rng), u(rng), u(rng)); };
  Motion m = RestMotion(frames, fps);
  for (int j = 1; j < J; ++j) {
    const Vec3 axis = Vec3(u(rng), u(rng), 1.0).normalized();
    const double turn = Deg2Rad(bone_turn_deg) * std::abs(u(rng)), length = 1.025 + 0.225 * u(rng);
    m.skeleton.offsets[j] = length * (Eigen::AngleAxisd(turn, axis) * m.skeleton.offsets[j]);
  }
  std::vector<Vec3> mean(J), amplitude(J), rate(J), phase(J);
  for (int j = 0; j < J; ++j) {
    // The spine bends over three joints: less at each, so that the body stays upright.
    const bool spine = j == smpl::kSpine1 || j == smpl::kSpine2 || j == smpl::kSpine3;
    mean[j] = (spine ? 0.1 : 0.2) * random_vec();
    amplitude[j] = (spine ? 0.15 : 0.4) * random_vec();
    rate[j] = 2.0 * Vec3::Ones() + random_vec();
    phase[j] = 3.0 * random_vec();
  }
  for (std::size_t f = 0; f < frames; ++f) {
    const double t = static_cast<double>(f) / fps;
    Mat3* r = &m.rotations[f * J];
    for (int j = 0; j < J; ++j) {
      const Vec3 s = (rate[j] * t + phase[j]).array().sin();
      r[j] = AxisAngleToMatrix(Vec3(mean[j] + amplitude[j].cwiseProduct(s)));
    }
    for (int knee : {smpl::kLeftKnee, smpl::kRightKnee})  // the shin swings back
      r[knee] = AxisRotation(0, 0.8 + 0.6 * std::sin(2 * t + knee)) *
                AxisRotation(1, 0.15 * std::sin(3 * t + knee));
    for (int elbow : {smpl::kLeftElbow, smpl::kRightElbow}) {  // the forearm swings forward
      const double side = elbow == smpl::kLeftElbow ? -1.0 : 1.0;
      r[elbow] = AxisRotation(0, 0.4 * std::sin(2.5 * t + elbow)) *
                 AxisRotation(1, side * (0.9 + 0.5 * std::sin(2 * t + elbow)));
      if (straight_arms) r[elbow] = Mat3::Identity();
    }
    r[smpl::kPelvis] = AxisRotation(1, 0.5 * t) * r[smpl::kPelvis];
    m.translations[f * J] = Vec3(std::sin(0.5 * t), 0.9 + 0.03 * std::sin(4 * t), 0.8 * t);
    for (int j = 1; j < J; ++j) m.translations[f * J + j] = m.skeleton.offsets[j];
  }
  return m;
}

// The arrays of one AMASS sequence: poses frames x width axis-angle values (156 for SMPL-H),
// trans frames x 3 (Z-up metres), 16 betas, the frame rate.
struct AmassArrays {
  std::size_t frames = 0, width = 156;
  std::vector<double> poses, trans, betas;
  double fps = 120.0;
};

// Poses uniform in [-1, 1] rad per component, trans in [-2, 2] m, independent per frame.
inline AmassArrays RandomAmassArrays(std::size_t frames, std::size_t width, unsigned seed,
                                     double fps = 120.0) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> angle(-1.0, 1.0), pos(-2.0, 2.0);
  AmassArrays s;
  s.frames = frames;
  s.width = width;
  s.fps = fps;
  for (std::size_t i = 0; i < frames * width; ++i) s.poses.push_back(angle(rng));
  for (std::size_t i = 0; i < frames * 3; ++i) s.trans.push_back(pos(rng));
  for (int i = 0; i < 16; ++i) s.betas.push_back(angle(rng));
  return s;
}

// The members of an AMASS motion file (male, with the dmpls AMASS also ships).
inline NpzArchive AmassArchive(const AmassArrays& s) {
  NpzArchive npz;
  npz["poses"] = NpyArray::FromDoubles({s.frames, s.width}, s.poses);
  npz["trans"] = NpyArray::FromDoubles({s.frames, 3}, s.trans);
  npz["betas"] = NpyArray::FromDoubles({16}, s.betas);
  npz["gender"] = NpyArray::FromUnicode("male");
  npz["mocap_framerate"] = NpyArray::FromDoubles({}, {s.fps});
  npz["dmpls"] = NpyArray::FromDoubles({s.frames, 8}, std::vector<double>(s.frames * 8, 0.0));
  return npz;
}

}  // namespace ap::test
