// kinect_probe: run under `fakenect DIR kinect_probe FRAMES` by test_kinect. Opens the Kinect source
// (which fakenect's libfreenect replaces), reads every frame of the recording written by
// kinect_recording.hpp and checks it: depth converted to metres (2047 = NaN) and the RGB image. Prints
// one line "frames N ok" or what differed; exit 0 only when every frame matched.
#include <cmath>
#include <cstdio>
#include <cstdlib>

#include "kinect_recording.hpp"
#include "mrnav/pipeline/kinect.hpp"

int main(int argc, char** argv) {
  using namespace mrnav;
  const int want = argc > 1 ? std::atoi(argv[1]) : 1;
  MonotonicClock clock;
  try {
    pipeline::KinectSource src(0, pipeline::SourceOptions::Kinect{.max_depth_m = 10.0}, clock);
    pipeline::KinectDepthTable table(10.0);
    pipeline::Frame f;
    int frames = 0, bad = 0;
    int64_t last_t = 0;
    for (int tries = 0; tries < 200 && frames < want; ++tries) {
      const auto r = src.capture(f, 500);
      if (r.status == pipeline::CaptureStatus::End) break;
      if (r.status != pipeline::CaptureStatus::Frame) continue;
      if (f.width != 640 || f.height != 480 || f.format != vision::PixelFormat::Rgb24 || f.depth_m.width() != 640) {
        std::printf("frame %d: wrong shape %dx%d format %d depth %dx%d\n", frames, f.width, f.height, int(f.format),
                    f.depth_m.width(), f.depth_m.height());
        return 1;
      }
      if (f.stamp.t_ns < last_t) ++bad;
      last_t = f.stamp.t_ns;
      for (int y = 0; y < 480; y += 7)
        for (int x = 0; x < 640; x += 5) {
          const uint16_t raw = test::kinect_raw_at(x, y, frames);
          const float d = f.depth_m(x, y);
          const float expect = table(raw);
          const bool ok = raw == 2047 ? std::isnan(d) : (std::isnan(expect) ? std::isnan(d) : d == expect);
          uint8_t rgb[3];
          test::kinect_rgb_at(x, y, frames, rgb);
          const uint8_t* px = &f.pixels[size_t(y) * f.row_bytes + size_t(x) * 3];
          if (!ok || px[0] != rgb[0] || px[1] != rgb[1] || px[2] != rgb[2]) {
            if (bad++ < 3)
              std::printf("frame %d (%d, %d): depth %g expected %g (raw %u), rgb %u %u %u expected %u %u %u\n", frames,
                          x, y, d, expect, raw, px[0], px[1], px[2], rgb[0], rgb[1], rgb[2]);
          }
        }
      ++frames;
    }
    std::printf("frames %d %s (depth frames %llu, video frames %llu)\n", frames, bad == 0 && frames == want ? "ok" : "BAD",
                static_cast<unsigned long long>(src.depth_frames()), static_cast<unsigned long long>(src.video_frames()));
    return bad == 0 && frames == want ? 0 : 1;
  } catch (const std::exception& e) {
    std::printf("error: %s\n", e.what());
    return 1;
  }
}
