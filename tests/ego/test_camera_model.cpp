// The camera model of the ego kernels: distortion and its inverse, Jacobians against finite differences,
// the motion-field bases against finite differences of the exact two-view transfer, --intrinsics parsing.
#include <gtest/gtest.h>

#include "mrnav/core/error.hpp"
#include "mrnav/ego/camera_model.hpp"
#include "mrnav/ego/motion.hpp"

using namespace mrnav;
using namespace mrnav::ego;

namespace {

Intrinsics tum() { return parse_intrinsics("517.3,516.5,318.6,255.3,0.2624,-0.9531,-0.0054,0.0026,1.1633", 640, 480); }

TEST(EgoCamera, UndistortInvertsDistortOverTheImage) {
  const CameraModel cam(tum());
  for (int y = 0; y < 480; y += 8)
    for (int x = 0; x < 640; x += 8) {
      const auto n = cam.normalized(x, y);
      ASSERT_TRUE(n) << x << "," << y;
      const Eigen::Vector2d p = cam.pixel(*n);
      EXPECT_NEAR(p.x(), x, 1e-7);
      EXPECT_NEAR(p.y(), y, 1e-7);
    }
}

TEST(EgoCamera, JacobiansMatchFiniteDifferences) {
  const CameraModel cam(tum());
  const double h = 1e-6;
  for (const Eigen::Vector2d& n : {Eigen::Vector2d(0.1, -0.2), Eigen::Vector2d(-0.55, 0.4), Eigen::Vector2d(0.6, 0.45)}) {
    const Eigen::Matrix2d j = cam.pixel_jacobian(n);
    for (int c = 0; c < 2; ++c) {
      Eigen::Vector2d d = Eigen::Vector2d::Zero();
      d[c] = h;
      const Eigen::Vector2d fd = (cam.pixel(n + d) - cam.pixel(n - d)) / (2 * h);
      EXPECT_NEAR((j.col(c) - fd).norm(), 0.0, 1e-5 * fd.norm() + 1e-6) << "column " << c << " at " << n.transpose();
    }
  }
}

// The bases are the derivative of the exact transfer pixel(proj(R^T (n, 1) - rho R^T t)) at zero motion.
TEST(EgoCamera, MotionFieldIsTheDerivativeOfTheExactTransfer) {
  const CameraModel cam(tum());
  const double rho = 0.7, h = 1e-7;
  for (const Eigen::Vector2d& n : {Eigen::Vector2d(0.05, -0.1), Eigen::Vector2d(-0.5, 0.35)}) {
    const Matrix26 w = [&] {
      Matrix26 m;
      m << rho * translation_basis_n(n), rotation_basis_n(n);
      return Matrix26(cam.pixel_jacobian(n) * m);
    }();
    for (int k = 0; k < 6; ++k) {
      auto at = [&](double e) {
        Motion mo;
        if (k < 3) mo.translation[k] = e;
        else mo.rotation[k - 3] = e;
        const Transfer xf = Transfer::of(mo);
        const Eigen::Vector3d X = xf.m * Eigen::Vector3d(n.x(), n.y(), 1) - rho * xf.s;
        return cam.pixel(X.head<2>() / X.z());
      };
      const Eigen::Vector2d fd = (at(h) - at(-h)) / (2 * h);
      EXPECT_NEAR((w.col(k) - fd).norm(), 0.0, 1e-4 * (1 + fd.norm())) << "basis " << k << " at " << n.transpose();
    }
  }
}

TEST(EgoCamera, ParseIntrinsics) {
  const Intrinsics k = parse_intrinsics("500, 501,320.5,240", 640, 480);
  EXPECT_EQ(k.fx, 500);
  EXPECT_EQ(k.fy, 501);
  EXPECT_EQ(k.cx, 320.5);
  EXPECT_FALSE(k.distorted());
  EXPECT_TRUE(tum().distorted());
  EXPECT_EQ(tum().distortion[4], 1.1633);
  EXPECT_THROW(parse_intrinsics("500,500,320", 640, 480), InputError);
  EXPECT_THROW(parse_intrinsics("500,500,320,x", 640, 480), InputError);
  EXPECT_THROW(parse_intrinsics("-5,500,320,240", 640, 480), InputError);
  EXPECT_THROW(parse_intrinsics("500,500,320,240,1,2", 640, 480), InputError);
}

TEST(EgoCamera, LevelIntrinsicsFollowTheZoomConvention) {
  Intrinsics k0 = tum();
  const Intrinsics k2 = level_intrinsics(k0, 160, 120, 4.0, 4.0);
  // Level pixel x is level-0 pixel 4x: the principal point and focal length scale by 1/4 exactly.
  EXPECT_DOUBLE_EQ(k2.cx * 4, k0.cx);
  EXPECT_DOUBLE_EQ(k2.fx * 4, k0.fx);
  EXPECT_EQ(k2.distortion, k0.distortion);
}

}  // namespace
