// Skeleton, SMPL-22 and forward kinematics; see skeleton.h.
#include "core/skeleton.h"

#include <sstream>

namespace ap {

int Skeleton::Find(const std::string& name) const {
  for (int j = 0; j < size(); ++j)
    if (names[j] == name) return j;
  return -1;
}

std::string Skeleton::Validate() const {
  std::ostringstream err;
  if (names.empty()) return "skeleton has no joints";
  if (parents.size() != names.size() || offsets.size() != names.size()) {
    err << "skeleton has " << names.size() << " names, " << parents.size() << " parents and "
        << offsets.size() << " offsets; they must agree";
    return err.str();
  }
  if (parents[0] != -1) return "joint 0 ('" + names[0] + "') must be the root (parent -1)";
  for (int j = 1; j < size(); ++j) {
    if (parents[j] < 0 || parents[j] >= j) {
      err << "joint " << j << " ('" << names[j] << "') has parent " << parents[j]
          << "; parents must come before their children";
      return err.str();
    }
  }
  return "";
}

bool Skeleton::HasReferenceRoot() const {
  if (size() < 3) return false;
  int children = 0;
  for (int j = 1; j < size(); ++j) children += parents[j] == 0 ? 1 : 0;
  return children == 1;
}

std::vector<Vec3> Skeleton::RestPositions() const {
  std::vector<Vec3> p(names.size());
  for (int j = 0; j < size(); ++j) p[j] = parents[j] < 0 ? offsets[j] : p[parents[j]] + offsets[j];
  return p;
}

Skeleton Skeleton::FromRestPositions(std::vector<std::string> names, std::vector<int> parents,
                                     const std::vector<Vec3>& rest) {
  Skeleton s;
  s.offsets.resize(rest.size());
  for (std::size_t j = 0; j < rest.size(); ++j)
    s.offsets[j] = parents[j] < 0 ? rest[j] : Vec3(rest[j] - rest[parents[j]]);
  s.names = std::move(names);
  s.parents = std::move(parents);
  return s;
}

const Skeleton& Smpl22() {
  static const Skeleton skel = [] {
    std::vector<std::string> names = {
        "pelvis",     "left_hip",      "right_hip",      "spine1",      "left_knee",
        "right_knee", "spine2",        "left_ankle",     "right_ankle", "spine3",
        "left_foot",  "right_foot",    "neck",           "left_collar", "right_collar",
        "head",       "left_shoulder", "right_shoulder", "left_elbow",  "right_elbow",
        "left_wrist", "right_wrist"};
    std::vector<int> parents = {-1, 0, 0, 0, 1,  2,  3,  4,  5,  6,  7,
                                8,  9, 9, 9, 12, 13, 14, 16, 17, 18, 19};
    std::vector<Vec3> rest = {{-0.001795, -0.223333, 0.028219},  {0.067725, -0.314740, 0.021404},
                              {-0.069466, -0.313855, 0.023899},  {-0.004328, -0.114370, 0.001523},
                              {0.102001, -0.689938, 0.016908},   {-0.107756, -0.696424, 0.015049},
                              {0.001159, 0.020810, 0.002615},    {0.088406, -1.087899, -0.026785},
                              {-0.091982, -1.094839, -0.027263}, {0.002616, 0.073732, 0.028040},
                              {0.114764, -1.143690, 0.092503},   {-0.117354, -1.142983, 0.096085},
                              {-0.000162, 0.287603, -0.014817},  {0.081461, 0.195482, -0.006050},
                              {-0.079143, 0.192565, -0.010575},  {0.004990, 0.352572, 0.036532},
                              {0.172438, 0.225951, -0.014918},   {-0.175155, 0.225116, -0.019719},
                              {0.432050, 0.213179, -0.042374},   {-0.428897, 0.211787, -0.041119},
                              {0.681284, 0.222165, -0.043545},   {-0.684196, 0.219560, -0.046679}};
    return Skeleton::FromRestPositions(std::move(names), std::move(parents), rest);
  }();
  return skel;
}

namespace {
template <typename TranslationOf>
void RunFk(const Skeleton& skel, const Mat3* local_rot, std::size_t frames, Mat3* global_rot,
           Vec3* global_pos, TranslationOf translation_of) {
  const std::size_t J = skel.names.size();
  std::vector<Mat3> R(J);
  std::vector<Vec3> p(J);
  for (std::size_t f = 0; f < frames; ++f) {
    const Mat3* L = local_rot + f * J;
    for (std::size_t j = 0; j < J; ++j) {
      const int parent = skel.parents[j];
      const Vec3 t = translation_of(f, j);
      if (parent < 0) {
        R[j] = L[j];
        p[j] = t;
      } else {
        R[j] = R[parent] * L[j];
        p[j] = p[parent] + R[parent] * t;
      }
      if (global_rot) global_rot[f * J + j] = R[j];
      if (global_pos) global_pos[f * J + j] = p[j];
    }
  }
}
}  // namespace

void ForwardKinematics(const Skeleton& skel, const Mat3* local_rot, const Vec3* root_translation,
                       std::size_t frames, Mat3* global_rot, Vec3* global_pos) {
  RunFk(skel, local_rot, frames, global_rot, global_pos, [&](std::size_t f, std::size_t j) {
    return j == 0 ? Vec3(root_translation[f] + skel.offsets[0]) : skel.offsets[j];
  });
}

void ForwardKinematicsWithTranslations(const Skeleton& skel, const Mat3* local_rot,
                                       const Vec3* local_trans, std::size_t frames,
                                       Mat3* global_rot, Vec3* global_pos) {
  const std::size_t J = skel.names.size();
  RunFk(skel, local_rot, frames, global_rot, global_pos,
        [&](std::size_t f, std::size_t j) { return local_trans[f * J + j]; });
}

void GlobalToLocal(const Skeleton& skel, const Mat3* global_rot, std::size_t frames,
                   Mat3* local_rot) {
  const std::size_t J = skel.names.size();
  for (std::size_t f = 0; f < frames; ++f) {
    const Mat3* G = global_rot + f * J;
    for (std::size_t j = 0; j < J; ++j) {
      const int parent = skel.parents[j];
      local_rot[f * J + j] = parent < 0 ? G[j] : Mat3(G[parent].transpose() * G[j]);
    }
  }
}

}  // namespace ap
