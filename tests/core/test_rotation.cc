// Rotation conversions: round trips on random rotations to 1e-6, edge cases near 0 and pi.
#include <gtest/gtest.h>

#include <random>

#include "core/rotation.h"

namespace ap {
namespace {

Mat3 RandomRotation(std::mt19937& rng) {
  std::normal_distribution<double> n(0, 1);
  Quat q(n(rng), n(rng), n(rng), n(rng));
  return q.normalized().toRotationMatrix();
}

double MaxDiff(const Mat3& a, const Mat3& b) { return (a - b).cwiseAbs().maxCoeff(); }

TEST(Rotation, AxisAngleMatrixRoundTrip) {
  std::mt19937 rng(1);
  for (int i = 0; i < 2000; ++i) {
    const Mat3 R = RandomRotation(rng);
    EXPECT_LT(MaxDiff(AxisAngleToMatrix(MatrixToAxisAngle(R)), R), 1e-9);
  }
}

TEST(Rotation, AxisAngleNearZeroAndPi) {
  for (double angle : {0.0, 1e-12, 1e-8, 1e-5, 1e-3, kPi - 1e-3, kPi - 1e-7, kPi}) {
    const Vec3 axis = Vec3(0.3, -0.5, 0.8).normalized();
    const Vec3 aa = axis * angle;
    const Mat3 R = AxisAngleToMatrix(aa);
    const Mat3 ref = Eigen::AngleAxisd(angle, axis).toRotationMatrix();
    EXPECT_LT(MaxDiff(R, ref), 1e-12) << angle;
    const Vec3 back = MatrixToAxisAngle(R);
    // At pi, axis and -axis are the same rotation.
    EXPECT_LT(MaxDiff(AxisAngleToMatrix(back), R), 1e-9) << angle;
    EXPECT_NEAR(back.norm(), angle, 1e-6) << angle;
  }
}

TEST(Rotation, QuaternionRoundTrip) {
  std::mt19937 rng(2);
  for (int i = 0; i < 1000; ++i) {
    const Mat3 R = RandomRotation(rng);
    EXPECT_LT(MaxDiff(QuaternionToMatrix(MatrixToQuaternion(R)), R), 1e-12);
    const Vec3 aa = MatrixToAxisAngle(R);
    EXPECT_LT(MaxDiff(QuaternionToMatrix(AxisAngleToQuaternion(aa)), R), 1e-9);
  }
}

TEST(Rotation, SixDIsFirstTwoColumnsAndRoundTrips) {
  std::mt19937 rng(3);
  for (int i = 0; i < 1000; ++i) {
    const Mat3 R = RandomRotation(rng);
    const Vec6 d = MatrixToSixD(R);
    EXPECT_EQ(d.head<3>(), R.col(0));
    EXPECT_EQ(d.tail<3>(), R.col(1));
    EXPECT_LT(MaxDiff(SixDToMatrix(d), R), 1e-12);
  }
}

TEST(Rotation, SixDGramSchmidtOrthonormalises) {
  Vec6 d;
  d << 2, 0, 0, 1, 3, 0;  // unnormalised, non-orthogonal columns
  const Mat3 R = SixDToMatrix(d);
  EXPECT_LT(MaxDiff(R, Mat3::Identity()), 1e-12);
  d << 0, 0, 0, 0, 0, 0;  // degenerate: still a rotation, no NaN
  const Mat3 D = SixDToMatrix(d);
  EXPECT_TRUE(D.allFinite());
  EXPECT_LT(MaxDiff(D * D.transpose(), Mat3::Identity()), 1e-12);
  EXPECT_NEAR(D.determinant(), 1.0, 1e-12);
}

TEST(Rotation, EulerAllOrdersRoundTrip) {
  std::mt19937 rng(4);
  for (const char* name : {"XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX"}) {
    EulerOrder order;
    ASSERT_TRUE(EulerOrder::Parse(name, &order));
    EXPECT_EQ(order.Name(), name);
    for (int i = 0; i < 500; ++i) {
      const Mat3 R = RandomRotation(rng);
      const Vec3 e = MatrixToEuler(R, order);
      EXPECT_LT(MaxDiff(EulerToMatrix(e, order), R), 1e-9) << name;
    }
    // Gimbal lock: middle angle +-90 degrees.
    for (double mid : {kPi / 2, -kPi / 2}) {
      const Mat3 R = EulerToMatrix(Vec3(0.4, mid, -0.7), order);
      EXPECT_LT(MaxDiff(EulerToMatrix(MatrixToEuler(R, order), order), R), 1e-7) << name;
    }
  }
}

TEST(Rotation, EulerMatchesBvhChannelConvention) {
  // CHANNELS Zrotation Xrotation Yrotation: R = Rz(a) Rx(b) Ry(c).
  EulerOrder zxy;
  ASSERT_TRUE(EulerOrder::Parse("zxy", &zxy));
  const Vec3 e(0.3, -0.2, 1.1);
  const Mat3 ref = (Eigen::AngleAxisd(0.3, Vec3::UnitZ()) * Eigen::AngleAxisd(-0.2, Vec3::UnitX()) *
                    Eigen::AngleAxisd(1.1, Vec3::UnitY()))
                       .toRotationMatrix();
  EXPECT_LT(MaxDiff(EulerToMatrix(e, zxy), ref), 1e-14);
  EulerOrder bad;
  EXPECT_FALSE(EulerOrder::Parse("XXY", &bad));
  EXPECT_FALSE(EulerOrder::Parse("XY", &bad));
  EXPECT_FALSE(EulerOrder::Parse("XYW", &bad));
}

TEST(Rotation, SlerpEndpointsMidpointAndShortestPath) {
  const Quat a(Eigen::AngleAxisd(0.2, Vec3::UnitY()));
  const Quat b(Eigen::AngleAxisd(1.0, Vec3::UnitY()));
  EXPECT_LT(MaxDiff(Slerp(a, b, 0.0).toRotationMatrix(), a.toRotationMatrix()), 1e-12);
  EXPECT_LT(MaxDiff(Slerp(a, b, 1.0).toRotationMatrix(), b.toRotationMatrix()), 1e-12);
  const Quat mid(Eigen::AngleAxisd(0.6, Vec3::UnitY()));
  EXPECT_LT(MaxDiff(Slerp(a, b, 0.5).toRotationMatrix(), mid.toRotationMatrix()), 1e-12);
  Quat negb = b;
  negb.coeffs() = -negb.coeffs();  // same rotation, other hemisphere
  EXPECT_LT(MaxDiff(Slerp(a, negb, 0.5).toRotationMatrix(), mid.toRotationMatrix()), 1e-12);
}

TEST(Rotation, BatchedFormsAgreeWithSingle) {
  std::mt19937 rng(5);
  const std::size_t n = 64;
  std::vector<double> R(9 * n), aa(3 * n), R2(9 * n), six(6 * n), q(4 * n);
  for (std::size_t i = 0; i < n; ++i) StoreMat3(RandomRotation(rng), R.data() + 9 * i);
  MatrixToAxisAngle(R.data(), aa.data(), n);
  AxisAngleToMatrix(aa.data(), R2.data(), n);
  for (std::size_t i = 0; i < 9 * n; ++i) EXPECT_NEAR(R[i], R2[i], 1e-9);
  MatrixToSixD(R.data(), six.data(), n);
  SixDToMatrix(six.data(), R2.data(), n);
  for (std::size_t i = 0; i < 9 * n; ++i) EXPECT_NEAR(R[i], R2[i], 1e-12);
  MatrixToQuaternion(R.data(), q.data(), n);
  QuaternionToMatrix(q.data(), R2.data(), n);
  for (std::size_t i = 0; i < 9 * n; ++i) EXPECT_NEAR(R[i], R2[i], 1e-12);
  std::vector<float> Rf(R.begin(), R.end()), sixf(6 * n), Rf2(9 * n);
  MatrixToSixD(Rf.data(), sixf.data(), n);
  SixDToMatrix(sixf.data(), Rf2.data(), n);
  for (std::size_t i = 0; i < 9 * n; ++i) EXPECT_NEAR(Rf[i], Rf2[i], 1e-5f);
}

}  // namespace
}  // namespace ap
