// Synthetic smooth motion and its tracker features; see synthetic_source.h.
#include "offline/train/synthetic_source.h"

#include <random>
#include <string>

#include "core/error.h"
#include "core/skeleton.h"
#include "offline/metrics.h"

namespace ap {

void TrackerFeatures(const Mat3* rot_prev, const Mat3* rot, const Vec3* pos_prev, const Vec3* pos,
                     int n, float* out) {
  for (int k = 0; k < n; ++k) {
    const Vec6 r = MatrixToSixD(rot[k]);
    const Vec6 v = MatrixToSixD(Mat3(rot_prev[k].transpose() * rot[k]));
    for (int i = 0; i < 6; ++i) {
      out[6 * k + i] = static_cast<float>(r[i]);
      out[6 * n + 6 * k + i] = static_cast<float>(v[i]);
    }
    for (int i = 0; i < 3; ++i) {
      out[12 * n + 3 * k + i] = static_cast<float>(pos[k][i]);
      out[15 * n + 3 * k + i] = static_cast<float>(pos[k][i] - pos_prev[k][i]);
    }
  }
}

SyntheticWindowSource::SyntheticWindowSource(int sequences, int frames, std::uint64_t seed,
                                             bool pelvis)
    : feature_dim_(pelvis ? 72 : 54), frames_(frames), seed_(seed ^ 0x9E3779B97F4A7C15ull) {
  if (sequences < 1 || frames < 2)
    throw Error("synthetic source: needs at least 1 sequence of 2 frames");
  const Skeleton& skel = Smpl22();
  const int J = smpl::kNumJoints;
  std::mt19937_64 gen(seed);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  const std::vector<int> trackers =
      pelvis ? std::vector<int>{15, 20, 21, 0} : std::vector<int>{15, 20, 21};
  const int n = static_cast<int>(trackers.size());
  const double fps = 60.0;
  for (int s = 0; s < sequences; ++s) {
    // Per joint and axis: two sinusoids (amplitude, frequency in Hz, phase) around a bias.
    struct Wave {
      double bias, a1, f1, p1, a2, f2, p2;
    };
    std::vector<Wave> waves(J * 3);
    for (Wave& w : waves)
      w = {0.3 * u(gen), 0.4 * u(gen),  0.2 + 0.8 * std::abs(u(gen)),
           3.0 * u(gen), 0.15 * u(gen), 1.0 + 1.0 * std::abs(u(gen)),
           3.0 * u(gen)};
    const double yaw_rate = 0.5 * u(gen), speed = 0.8 * u(gen), heading = 3.0 * u(gen);
    std::vector<Mat3> local(static_cast<std::size_t>(frames) * J), global(local.size());
    std::vector<Vec3> root(frames), gpos(local.size());
    for (int f = 0; f < frames; ++f) {
      const double t = f / fps;
      for (int j = 0; j < J; ++j) {
        Vec3 aa;
        for (int a = 0; a < 3; ++a) {
          const Wave& w = waves[j * 3 + a];
          aa[a] = w.bias + w.a1 * std::sin(2 * kPi * w.f1 * t + w.p1) +
                  w.a2 * std::sin(2 * kPi * w.f2 * t + w.p2);
        }
        if (j == 0) {  // the root turns about +Y and tilts a little
          aa = Vec3(0.3 * aa[0], 0, 0.3 * aa[2]);
          local[f * J] = AxisRotation(1, heading + yaw_rate * t) * AxisAngleToMatrix(aa);
        } else {
          local[f * J + j] = AxisAngleToMatrix(aa);
        }
      }
      root[f] = Vec3(speed * t * std::sin(heading), 0.05 * std::sin(3 * t),
                     speed * t * std::cos(heading));
    }
    ForwardKinematics(skel, local.data(), root.data(), frames, global.data(), gpos.data());
    std::vector<float> feat(static_cast<std::size_t>(frames) * feature_dim_),
        targ(static_cast<std::size_t>(frames) * 132);
    std::vector<Mat3> rp(n), rc(n);
    std::vector<Vec3> pp(n), pc(n);
    for (int f = 0; f < frames; ++f) {
      const int fp = f > 0 ? f - 1 : 0;
      for (int k = 0; k < n; ++k) {
        rp[k] = global[fp * J + trackers[k]];
        rc[k] = global[f * J + trackers[k]];
        pp[k] = gpos[fp * J + trackers[k]];
        pc[k] = gpos[f * J + trackers[k]];
      }
      TrackerFeatures(rp.data(), rc.data(), pp.data(), pc.data(), n, &feat[f * feature_dim_]);
      for (int j = 0; j < J; ++j) {
        const Vec6 d = MatrixToSixD(local[f * J + j]);
        for (int i = 0; i < 6; ++i) targ[f * 132 + 6 * j + i] = static_cast<float>(d[i]);
      }
    }
    std::vector<float> contact(static_cast<std::size_t>(frames) * 2);
    for (int f = 0; f < frames; ++f) {
      const int a = f + 1 < frames ? f : f - 1;
      for (int side = 0; side < 2; ++side) {
        const int j = side == 0 ? smpl::kLeftFoot : smpl::kRightFoot;
        contact[f * 2 + side] = FootStands(gpos[a * J + j], gpos[(a + 1) * J + j], fps) ? 1.f : 0.f;
      }
    }
    features_.push_back(std::move(feat));
    targets_.push_back(std::move(targ));
    contacts_.push_back(std::move(contact));
  }
}

void SyntheticWindowSource::Sample(std::uint64_t first, int batch, int window, float* features,
                                   float* targets, float* contacts) {
  if (window < 1 || window > frames_ - 1)
    throw Error("synthetic source: window " + std::to_string(window) +
                " does not fit sequences of " + std::to_string(frames_) + " frames");
  std::uniform_int_distribution<int> seq(0, static_cast<int>(features_.size()) - 1);
  std::uniform_int_distribution<int> start(1, frames_ - window);  // frame 0 has no velocity
  const std::size_t fd = static_cast<std::size_t>(feature_dim_);
  for (int b = 0; b < batch; ++b) {
    std::mt19937_64 rng(WindowSeed(seed_, first + static_cast<std::uint64_t>(b)));
    const int s = seq(rng), f0 = start(rng);
    std::copy_n(&features_[s][f0 * fd], window * fd, features + b * window * fd);
    std::copy_n(&targets_[s][f0 * 132], window * 132, targets + b * window * 132);
    if (contacts) std::copy_n(&contacts_[s][f0 * 2], window * 2, contacts + b * window * 2);
  }
}

}  // namespace ap
