// SMPL / SMPL+H model.npz to an SMPL-22 skeleton; see smpl_model.h.
#include "io/smpl_model.h"

#include <cmath>

#include "core/error.h"
#include "io/npy.h"

namespace ap {
namespace {

[[noreturn]] void Fail(const std::string& where, const std::string& what) {
  throw Error(where + ": " + what);
}

const NpyArray& Member(const NpzArchive& npz, const std::string& path, const std::string& name) {
  auto it = npz.find(name);
  if (it == npz.end()) Fail(path, "not an SMPL model: no '" + name + "' array");
  return it->second;
}

std::vector<double> FiniteValues(const NpyArray& a) {
  std::vector<double> v = a.ToDoubles();
  for (double x : v)
    if (!std::isfinite(x)) Fail(a.origin, "has a non-finite value");
  return v;
}

}  // namespace

SmplModel LoadSmplModel(const std::string& path) {
  const NpzArchive npz =
      ReadNpzMembers(path, {"J_regressor", "v_template", "shapedirs", "kintree_table"});
  const NpyArray& vt = Member(npz, path, "v_template");
  const NpyArray& sd = Member(npz, path, "shapedirs");
  const NpyArray& jr = Member(npz, path, "J_regressor");
  const NpyArray& kt = Member(npz, path, "kintree_table");

  if (vt.ndim() != 2 || vt.shape[1] != 3 || vt.shape[0] == 0)
    Fail(vt.origin, "expected V x 3 vertices, found shape " + vt.shape_string());
  const std::size_t V = vt.shape[0];
  if (sd.ndim() != 3 || sd.shape[0] != V || sd.shape[1] != 3)
    Fail(sd.origin, "expected " + std::to_string(V) + " x 3 x K, found shape " + sd.shape_string());
  const std::size_t K = sd.shape[2];
  if (jr.ndim() != 2 || jr.shape[1] != V || jr.shape[0] < smpl::kNumJoints)
    Fail(jr.origin, "expected a dense J x " + std::to_string(V) +
                        " matrix with J >= 22, found shape " + jr.shape_string());
  const std::size_t J = jr.shape[0];
  if (kt.ndim() != 2 || kt.shape[0] != 2 || kt.shape[1] != J)
    Fail(kt.origin, "expected shape (2, " + std::to_string(J) + "), found " + kt.shape_string());

  SmplModel m;
  m.path = path;
  const std::vector<double> vtv = FiniteValues(vt), sdv = FiniteValues(sd), jrv = FiniteValues(jr);
  m.v_template.resize(static_cast<Eigen::Index>(V), 3);
  for (std::size_t v = 0; v < V; ++v)
    for (std::size_t c = 0; c < 3; ++c)
      m.v_template(static_cast<Eigen::Index>(v), static_cast<Eigen::Index>(c)) = vtv[v * 3 + c];
  m.shapedirs.resize(static_cast<Eigen::Index>(3 * V), static_cast<Eigen::Index>(K));
  for (std::size_t r = 0; r < 3 * V; ++r)
    for (std::size_t k = 0; k < K; ++k)
      m.shapedirs(static_cast<Eigen::Index>(r), static_cast<Eigen::Index>(k)) = sdv[r * K + k];
  m.j_regressor.resize(static_cast<Eigen::Index>(J), static_cast<Eigen::Index>(V));
  for (std::size_t j = 0; j < J; ++j)
    for (std::size_t v = 0; v < V; ++v)
      m.j_regressor(static_cast<Eigen::Index>(j), static_cast<Eigen::Index>(v)) = jrv[j * V + v];

  // kintree_table: row 0 parents, row 1 the joint ids; the root's parent is -1 or 2^32 - 1.
  const std::vector<double> ktv = kt.ToDoubles();
  m.parents.assign(J, -2);
  for (std::size_t c = 0; c < J; ++c) {
    const double child = ktv[J + c], parent = ktv[c];
    if (!(child >= 0 && child < static_cast<double>(J)) || child != std::floor(child))
      Fail(kt.origin, "column " + std::to_string(c) + " names joint " + std::to_string(child) +
                          ", outside 0.." + std::to_string(J - 1));
    const auto ci = static_cast<std::size_t>(child);
    if (m.parents[ci] != -2) Fail(kt.origin, "joint " + std::to_string(ci) + " appears twice");
    m.parents[ci] =
        (parent >= 0 && parent < static_cast<double>(J)) ? static_cast<int>(parent) : -1;
  }
  const std::vector<int>& want = Smpl22().parents;
  for (std::size_t j = 0; j < want.size(); ++j)
    if (m.parents[j] != want[j])
      Fail(kt.origin, "joint " + std::to_string(j) + " ('" + Smpl22().names[j] + "') has parent " +
                          std::to_string(m.parents[j]) + ", SMPL-22 says " +
                          std::to_string(want[j]) + "; not an SMPL / SMPL+H model");
  return m;
}

Eigen::MatrixXd SmplModel::Joints(const std::vector<double>& betas) const {
  Eigen::VectorXd b = Eigen::VectorXd::Zero(shapedirs.cols());
  for (Eigen::Index k = 0; k < b.size() && k < static_cast<Eigen::Index>(betas.size()); ++k)
    b[k] = betas[static_cast<std::size_t>(k)];
  const Eigen::VectorXd offset = shapedirs * b;  // 3V
  Eigen::MatrixXd verts = v_template;
  for (Eigen::Index v = 0; v < verts.rows(); ++v)
    for (Eigen::Index c = 0; c < 3; ++c) verts(v, c) += offset[3 * v + c];
  return j_regressor * verts;
}

Skeleton SmplModel::Skeleton22(const std::vector<double>& betas) const {
  const Eigen::MatrixXd J = Joints(betas);
  std::vector<Vec3> rest(smpl::kNumJoints);
  for (int j = 0; j < smpl::kNumJoints; ++j) rest[j] = J.row(j).transpose();
  return Skeleton::FromRestPositions(Smpl22().names, Smpl22().parents, rest);
}

Skeleton LoadSmplSkeleton(const std::string& path, const std::vector<double>& betas) {
  return LoadSmplModel(path).Skeleton22(betas);
}

}  // namespace ap
