// The line pathway's GPU extension (FlfExtension, recorded into the GPU stage's command list) and the
// standalone detector (match::FlfDetector) run the one FLF per-pixel stage, match::FlfGpu: on a York
// Urban image at the working size they give the same label words and gradients, bit for bit (the GPU
// stage's level 0 is then the image converted to float, as by the detector's own conversion).
#include <algorithm>
#include <memory>
#include <vector>

#include <gtest/gtest.h>

#include "mrnav/core/io.hpp"
#include "mrnav/pathways/pathways.hpp"
#include "mrnav/pipeline/gpu_stage.hpp"
#include "test_support.hpp"

using namespace mrnav;

namespace {

class FlfExtensionTest : public test::GpuTest {};

TEST_F(FlfExtensionTest, GivesTheDetectorsPixelsOnYorkUrban) {
  MRNAV_REQUIRE_DATA(path, "lines/york-urban/P1020177/image.jpg");
  const ImageU8 img = io::read_gray(path);
  const match::FlfParams params;

  pipeline::Frame frame;
  frame.shape(img.width(), img.height(), vision::PixelFormat::Grey, img.width());
  std::copy(img.pixels().begin(), img.pixels().end(), frame.pixels.begin());
  std::vector<std::unique_ptr<pipeline::GpuExtension>> ext;
  ext.push_back(std::make_unique<pathways::FlfExtension>(params));
  pipeline::GpuStage stage(ctx(), pipeline::PyramidShape{img.width(), img.height(), 1, 0.5}, Intrinsics{},
                         std::move(ext));
  pipeline::GpuOutput out;
  auto r = stage.process(frame, out);
  ASSERT_TRUE(r) << r.error().what;
  const pathways::LinePixels* lp = out.output<pathways::LinePixels>();
  ASSERT_NE(lp, nullptr);

  match::FlfDetector det(ctx(), params, img.width(), img.height());
  match::LineSet lines;
  ASSERT_TRUE(det.detect(img, lines).has_value());
  const match::FlfPixelView d = det.pixels();
  ASSERT_EQ(lp->width, d.width);
  ASSERT_EQ(lp->height, d.height);
  EXPECT_TRUE(std::ranges::equal(lp->label, d.label));
  EXPECT_TRUE(std::ranges::equal(lp->grad, d.grad));

  // And so the same lines, grouped on the CPU from the extension's output.
  match::FlfGrouper grouper;
  match::LineSet from_extension;
  grouper.run(lp->view(), params, from_extension);
  ASSERT_GT(lines.size(), 100u);
  ASSERT_EQ(from_extension.size(), lines.size());
  for (size_t i = 0; i < lines.size(); ++i) {
    const match::Line &a = from_extension[i], &b = lines[i];
    EXPECT_TRUE(a.x1 == b.x1 && a.y1 == b.y1 && a.x2 == b.x2 && a.y2 == b.y2) << "line " << i;
  }
}

}  // namespace
