// A user's SMPL / SMPL+H model.npz (J_regressor, v_template, shapedirs, kintree_table) and the
// exact SMPL-22 skeleton it gives for a body shape: J = J_regressor (v_template + shapedirs betas).
#pragma once

#include <Eigen/Core>
#include <string>
#include <vector>

#include "core/skeleton.h"

namespace ap {

struct SmplModel {
  Eigen::MatrixXd j_regressor;  // J x V (J = 24 for SMPL, 52 for SMPL+H)
  Eigen::MatrixXd v_template;   // V x 3
  Eigen::MatrixXd shapedirs;    // 3V x K: row 3 v + c is vertex v, coordinate c
  std::vector<int> parents;     // J entries, -1 for the root (from kintree_table)
  std::string path;

  int num_betas() const { return static_cast<int>(shapedirs.cols()); }
  // J x 3 joint rest positions for these betas. Extra betas beyond num_betas() are ignored,
  // missing ones are zero (as SMPL code uses betas[:K]).
  Eigen::MatrixXd Joints(const std::vector<double>& betas) const;
  // The SMPL-22 skeleton (names from Smpl22(), first 22 joints) for these betas.
  Skeleton Skeleton22(const std::vector<double>& betas) const;
};

// Reads and checks the four arrays (other members such as posedirs are not read). Throws
// ap::Error naming the file and member when one is missing or has the wrong shape, or when the
// first 22 parents differ from SMPL-22's.
SmplModel LoadSmplModel(const std::string& path);

// LoadSmplModel(path).Skeleton22(betas).
Skeleton LoadSmplSkeleton(const std::string& path, const std::vector<double>& betas = {});

}  // namespace ap
