// Shader-vs-reference tests of the image kernels (shaders/convert_u8, blur_1d, resample, gradient, warp)
// against vision::ref, at awkward sizes and on real images from the shared data.
#include <cmath>
#include <map>
#include <random>

#include <gtest/gtest.h>

#include "mrnav/core/error.hpp"
#include "mrnav/core/io.hpp"
#include "mrnav/vision/image_ops.hpp"
#include "kernel_test.hpp"
#include "test_support.hpp"

using namespace mrnav;
using namespace mrnav::vision;
using gpu::Buffer;

namespace {

class ImageOpsTest : public test::GpuTest {
 protected:
  const ImageOps& ops() {
    static ImageOps* o = new ImageOps(ctx());
    return *o;
  }
  Buffer to_gpu(const ImageF& img) { return test::to_gpu(ctx(), img); }
  ImageF from_gpu(const Buffer& b, int w, int h) { return test::from_gpu(ctx(), b, w, h); }
};
using ImageOps = ImageOpsTest;

// The kernel harness's fixture with the kernels of the case's Context.
class ImageOpsKernel : public test::KernelTest {
 protected:
  const vision::ImageOps& ops() {
    static std::map<const gpu::Context*, vision::ImageOps*> per_context;
    auto*& o = per_context[&ctx()];
    if (!o) o = new vision::ImageOps(ctx());
    return *o;
  }
};

std::vector<uint8_t> random_bytes(size_t n, uint32_t seed) {
  std::mt19937 rng(seed);
  std::vector<uint8_t> v(n);
  for (auto& b : v) b = uint8_t(rng() & 0xff);
  return v;
}

// 8-bit grey, YUYV and RGB/BGR to float; rows padded as V4L2 may pad them. Exact up to float rounding.
// Widths and row lengths that are multiples of 4 take the four-pixel kernel (rows padded by 0 or 4
// bytes), the others the one-pixel kernel (rows padded by 3 bytes).
TEST_F(ImageOps, ConvertEveryFormatMatchesReference) {
  auto sizes = test::kAwkwardSizes;
  sizes.insert(sizes.end(), {{4, 1}, {8, 3}, {20, 7}, {320, 240}});
  for (auto [w, h] : sizes) {
    for (auto fmt : {PixelFormat::Grey, PixelFormat::Yuyv, PixelFormat::Rgb24, PixelFormat::Bgr24}) {
      SCOPED_TRACE(testing::Message() << w << "x" << h << " format " << int(fmt));
      const int row = w * bytes_per_pixel(fmt) + (w % 4 != 0 ? 3 : w % 8 == 0 ? 0 : 4);  // padded rows
      auto bytes = random_bytes(size_t(row) * size_t(h), uint32_t(w * 31 + h + int(fmt)));
      Buffer src(ctx(), (bytes.size() + 3) / 4 * 4), dst(ctx(), float_bytes(w, h));
      gpu::upload(ctx(), src, bytes.data(), bytes.size());
      ctx().submit_and_wait([&](gpu::CommandList& cmd) { ops().to_float(cmd, fmt, src, row, dst, w, h, 1.0f / 255); });
      auto ref = ref::u8_to_float(bytes, w, h, row, fmt, 1.0f / 255);
      EXPECT_TRUE(test::images_near(from_gpu(dst, w, h), ref, {1e-6, 1e-6}));
    }
  }
}

// Tolerance: float accumulation of <= 2r+1 taps over values <= 255: 2e-4 absolute.
using GaussianKernel = ImageOpsKernel;
TEST_P(GaussianKernel, MatchesTwin) {
  const int w = width(), h = height();
  for (double sigma : {0.8, 2.5}) {
    SCOPED_TRACE(testing::Message() << "sigma " << sigma);
    const ImageF img = test::random_image(w, h, uint32_t(w + h));
    EXPECT_TRUE(compare(
        [&] {
          GaussianTaps taps(ctx(), sigma);
          Buffer src = to_gpu(img), tmp(ctx(), float_bytes(w, h)), dst(ctx(), float_bytes(w, h));
          ctx().submit_and_wait([&](gpu::CommandList& cmd) { ops().gaussian(cmd, taps, src, tmp, dst, w, h); });
          return from_gpu(dst, w, h);
        },
        [&] { return ref::gaussian(img, sigma); }, {2e-4, 1e-5}));
  }
}
MRNAV_KERNEL_CASES(GaussianKernel, test::kAwkwardSizes);

// The zoom-by-1/2 step as two decimating passes: the Gaussian, then every other sample (ref::zoom_out at
// 0.5, whose bicubic sampling at integer positions returns the samples). With the zoom's taps (radius 5,
// the register window) and a wider kernel (radius 10, the general path), odd and tiny sizes. Tolerance:
// float accumulation, as GaussianMatchesReference.
TEST_F(ImageOps, ZoomHalfMatchesTheReferenceZoomOut) {
  auto sizes = test::kAwkwardSizes;
  sizes.insert(sizes.end(), {{6, 4}, {4, 11}});  // a side of at most 5: blur_1d.comp's general path
  for (auto [w, h] : sizes) {
    for (double sigma : {ref::zoom_sigma(0.5), 2.5}) {
      SCOPED_TRACE(testing::Message() << w << "x" << h << " sigma " << sigma);
      const ImageF img = test::random_image(w, h, uint32_t(3 * w + h));
      const int ow = ref::zoom_size(w, 0.5), oh = ref::zoom_size(h, 0.5);
      GaussianTaps taps(ctx(), sigma);
      Buffer src = to_gpu(img), tmp(ctx(), float_bytes(ow, h)), dst(ctx(), float_bytes(ow, oh));
      ctx().submit_and_wait([&](gpu::CommandList& cmd) { ops().zoom_half(cmd, taps, src, tmp, dst, w, h); });
      const ImageF smooth = ref::gaussian(img, sigma);
      ImageF want(ow, oh);
      for (int y = 0; y < oh; ++y)
        for (int x = 0; x < ow; ++x) want(x, y) = smooth(2 * x, 2 * y);
      EXPECT_TRUE(test::images_near(from_gpu(dst, ow, oh), want, {2e-4, 1e-5}));
      if (sigma == ref::zoom_sigma(0.5)) {
        EXPECT_TRUE(test::images_near(from_gpu(dst, ow, oh), ref::zoom_out(img, 0.5), {2e-4, 1e-5}));
      }
    }
  }
}

// Sampling tolerances: a float32 sample coordinate near x = 640 is exact to ~6e-5 px, and real or smooth
// random images change by up to ~80 grey levels per pixel, so interpolated values agree to ~5e-3 at worst
// (2e-5 of the 0-255 range); bilinear/bicubic arithmetic itself adds < 1e-4.
constexpr test::Tolerance kSampleTol{5e-3, 1e-5};

// Pyramid step (Gaussian then resample) at several factors, not only 0.5; bicubic and bilinear.
TEST_F(ImageOps, ResampleAnyFactorMatchesReference) {
  for (auto [w, h] : test::kAwkwardSizes) {
    for (double eta : {0.5, 0.8, 0.37}) {
      for (auto interp : {Interp::Bicubic, Interp::Bilinear}) {
        SCOPED_TRACE(testing::Message() << w << "x" << h << " eta " << eta << " interp " << int(interp));
        const ImageF img = test::smooth_random_image(w, h, uint32_t(w * 7 + h));
        const int ow = ref::zoom_size(w, eta), oh = ref::zoom_size(h, eta);
        const float s = float(1.0 / eta);
        Buffer src = to_gpu(img), dst(ctx(), float_bytes(ow, oh));
        ctx().submit_and_wait([&](gpu::CommandList& cmd) { ops().resample(cmd, interp, src, w, h, dst, ow, oh, s, s, 0.5f); });
        auto ref = ref::resample(img, ow, oh, s, s, 0.5, interp);
        EXPECT_TRUE(test::images_near(from_gpu(dst, ow, oh), ref, kSampleTol));
      }
    }
  }
}

TEST_F(ImageOps, ZoomOutPyramidMatchesReference) {
  const ImageF img = test::smooth_random_image(127, 129, 5);
  const double eta = 0.5;
  const int ow = ref::zoom_size(127, eta), oh = ref::zoom_size(129, eta);
  GaussianTaps taps(ctx(), ref::zoom_sigma(eta));
  Buffer src = to_gpu(img), tmp(ctx(), float_bytes(127, 129)), smooth(ctx(), float_bytes(127, 129)),
      dst(ctx(), float_bytes(ow, oh));
  ctx().submit_and_wait([&](gpu::CommandList& cmd) {
    ops().gaussian(cmd, taps, src, tmp, smooth, 127, 129);
    // smooth written by the blur, read by the resample
    cmd.barrier(gpu::Hazard::ComputeToCompute);
    ops().resample(cmd, Interp::Bicubic, smooth, 127, 129, dst, ow, oh, 2.0f, 2.0f);
  });
  EXPECT_TRUE(test::images_near(from_gpu(dst, ow, oh), ref::zoom_out(img, eta), kSampleTol));
}

// The pyramid step of the GPU stage and the egomotion, both of its paths (decimating passes at 1/2, the
// Gaussian and a resampling otherwise) against ref::zoom_out; at 1/2 a destination of another size is
// refused.
TEST_F(ImageOps, ZoomOutStepMatchesReferenceAtEveryZoom) {
  const ImageF img = test::smooth_random_image(127, 129, 6);
  Buffer src = to_gpu(img), tmp(ctx(), float_bytes(127, 129)), smooth(ctx(), float_bytes(127, 129));
  for (double eta : {0.5, 0.8, 0.37}) {
    SCOPED_TRACE(testing::Message() << "zoom " << eta);
    const int ow = ref::zoom_size(127, eta), oh = ref::zoom_size(129, eta);
    GaussianTaps taps(ctx(), ref::zoom_sigma(eta));
    Buffer dst(ctx(), float_bytes(ow, oh));
    ctx().submit_and_wait(
        [&](gpu::CommandList& cmd) { ops().zoom_out(cmd, taps, src, tmp, smooth, dst, 127, 129, ow, oh, eta); });
    EXPECT_TRUE(test::images_near(from_gpu(dst, ow, oh), ref::zoom_out(img, eta), kSampleTol));
  }
  GaussianTaps taps(ctx(), ref::zoom_sigma(0.5));
  Buffer dst(ctx(), float_bytes(64, 64));
  EXPECT_THROW(ctx().submit_and_wait(
                   [&](gpu::CommandList& cmd) { ops().zoom_out(cmd, taps, src, tmp, smooth, dst, 127, 129, 63, 65, 0.5); }),
               mrnav::Error);
}

using GradientKernel = ImageOpsKernel;
TEST_P(GradientKernel, MatchesTwin) {
  const int w = width(), h = height();
  const ImageF img = test::random_image(w, h, seed());
  Buffer src = to_gpu(img), gx(ctx(), float_bytes(w, h)), gy(ctx(), float_bytes(w, h));
  ctx().submit_and_wait([&](gpu::CommandList& cmd) { ops().gradient(cmd, src, gx, gy, w, h); });
  ImageF rx, ry;
  ref::gradient(img, rx, ry);
  EXPECT_TRUE(compare([&] { return from_gpu(gx, w, h); }, [&] { return rx; }, {1e-5, 1e-6})) << "x";
  EXPECT_TRUE(compare([&] { return from_gpu(gy, w, h); }, [&] { return ry; }, {1e-5, 1e-6})) << "y";
}
MRNAV_KERNEL_CASES(GradientKernel, test::kAwkwardSizes);

// Flow fields of up to +-6 px, some pixels warped far outside the image (clamped taps).
TEST_F(ImageOps, WarpBilinearAndBicubicMatchReference) {
  for (auto [w, h] : test::kAwkwardSizes) {
    for (auto interp : {Interp::Bicubic, Interp::Bilinear}) {
      SCOPED_TRACE(testing::Message() << w << "x" << h << " interp " << int(interp));
      const ImageF img = test::smooth_random_image(w, h, uint32_t(w + 11 * h));
      ImageF u = test::random_image(w, h, 1, -6.0f, 6.0f), v = test::random_image(w, h, 2, -6.0f, 6.0f);
      if (w * h > 1) u[0] = -1e4f, v[1 % u.size()] = 3e4f;
      Buffer src = to_gpu(img), bu = to_gpu(u), bv = to_gpu(v), dst(ctx(), float_bytes(w, h));
      ctx().submit_and_wait([&](gpu::CommandList& cmd) { ops().warp(cmd, interp, src, bu, bv, dst, w, h); });
      EXPECT_TRUE(test::images_near(from_gpu(dst, w, h), ref::warp(img, u, v, interp), kSampleTol));
    }
  }
}

// Real images: a Middlebury frame through every kernel.
TEST_F(ImageOps, RealImageThroughEveryKernel) {
  MRNAV_REQUIRE_DATA(path, "flow/middlebury-grove3/frame10.png");
  const ImageU8 grey = io::read_gray(path);
  const int w = grey.width(), h = grey.height();
  Buffer bytes(ctx(), (grey.size() + 3) / 4 * 4), f(ctx(), float_bytes(w, h)), tmp(ctx(), float_bytes(w, h)),
      smooth(ctx(), float_bytes(w, h)), gx(ctx(), float_bytes(w, h)), gy(ctx(), float_bytes(w, h)),
      warped(ctx(), float_bytes(w, h));
  gpu::upload(ctx(), bytes, grey.data(), grey.size());
  GaussianTaps taps(ctx(), 0.8);
  // A rotation-like flow field about the image centre.
  ImageF u(w, h), v(w, h);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) u(x, y) = 0.01f * float(y - h / 2), v(x, y) = -0.01f * float(x - w / 2);
  Buffer bu = to_gpu(u), bv = to_gpu(v);
  ctx().submit_and_wait([&](gpu::CommandList& cmd) {
    ops().to_float(cmd, PixelFormat::Grey, bytes, w, f, w, h);
    // f written by the conversion, read by the blur
    cmd.barrier(gpu::Hazard::ComputeToCompute);
    ops().gaussian(cmd, taps, f, tmp, smooth, w, h);
    // smooth written by the blur, read by gradient and warp
    cmd.barrier(gpu::Hazard::ComputeToCompute);
    ops().gradient(cmd, smooth, gx, gy, w, h);
    ops().warp(cmd, Interp::Bicubic, smooth, bu, bv, warped, w, h);
  });
  const ImageF rf = ref::u8_to_float(grey.pixels(), w, h, w, PixelFormat::Grey);
  const ImageF rs = ref::gaussian(rf, 0.8);
  ImageF rx, ry;
  ref::gradient(rs, rx, ry);
  EXPECT_TRUE(test::images_near(from_gpu(f, w, h), rf, {0, 0}));
  EXPECT_TRUE(test::images_near(from_gpu(smooth, w, h), rs, {2e-4, 1e-5}));
  EXPECT_TRUE(test::images_near(from_gpu(gx, w, h), rx, {2e-4, 1e-5}));
  EXPECT_TRUE(test::images_near(from_gpu(gy, w, h), ry, {2e-4, 1e-5}));
  EXPECT_TRUE(test::images_near(from_gpu(warped, w, h), ref::warp(rs, u, v, Interp::Bicubic), kSampleTol));
}

}  // namespace
