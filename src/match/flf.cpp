// Fast Line Finder: parameters, the per-pixel CPU reference, grouping and fitting, and the GPU detector.
#include "mrnav/match/flf.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstring>

#include <fmt/core.h>

#include "mrnav/core/error.hpp"
#include "mrnav/core/geometry.hpp"
#include "mrnav/gpu/buffer.hpp"
#include "mrnav/gpu/frame_ring.hpp"
#include "mrnav/gpu/staged_buffer.hpp"
#include "mrnav/vision/image_ops.hpp"

namespace mrnav::match {

void FlfParams::validate() const {
  auto bad = [](const char* name, double v, const char* range) {
    throw InputError(fmt::format("FLF parameter {}: {} is out of range {}", name, v, range));
  };
  if (!(mag_thresh > 0 && mag_thresh <= 1000)) bad("mag_thresh", mag_thresh, "(0, 1000]");
  if (n_buckets < 4 || n_buckets > 64) bad("n_buckets", n_buckets, "[4, 64]");
  if (bias_deg.size() > 4) bad("bias (count)", double(bias_deg.size()), "[0, 4]");
  for (double b : bias_deg)
    if (!std::isfinite(b)) bad("bias", b, "finite degrees");
  if (!(bias_window_deg >= 0 && bias_window_deg < 90)) bad("bias_window_deg", bias_window_deg, "[0, 90)");
  if (bias_window_deg > 0 && bias_deg.empty())
    throw InputError("FLF parameter bias_window_deg: needs at least one bias orientation");
  if (min_region_px < 1 || min_region_px > 100000) bad("min_region_px", min_region_px, "[1, 100000]");
  if (!(min_length_px >= 0 && min_length_px <= 10000)) bad("min_length_px", min_length_px, "[0, 10000]");
}

namespace {

// Partition A's start angle (radians, [0, 2 pi)): 0, or the first bias gradient direction minus half a
// bucket so that the bias orientation sits at a bucket centre.
double partition_offset(const FlfParams& p) {
  if (p.bias_deg.empty()) return 0.0;
  const double g0 = deg2rad(p.bias_deg[0] + 90.0);  // gradient is normal to the line
  double off = std::fmod(g0 - kPi / p.n_buckets, 2.0 * kPi);
  if (off < 0) off += 2.0 * kPi;
  return off;
}

}  // namespace

FlfPush flf_push(const FlfParams& p, int width, int height) {
  FlfPush push{};
  push.width = width;
  push.height = height;
  push.mag_thresh_sq = float(p.mag_thresh * p.mag_thresh);
  push.offset = float(partition_offset(p));
  push.n_fine = 2 * p.n_buckets;
  push.inv_fine = float(push.n_fine / (2.0 * kPi));
  push.overlap = p.overlap ? 1 : 0;
  push.n_bias = p.bias_window_deg > 0 ? int32_t(p.bias_deg.size()) : 0;
  push.bias_cos_min = float(std::cos(2.0 * deg2rad(p.bias_window_deg)));
  for (size_t k = 0; k < p.bias_deg.size() && k < 4; ++k) {
    const double g2 = 2.0 * deg2rad(p.bias_deg[k] + 90.0);
    push.bias_c2[k] = float(std::cos(g2));
    push.bias_s2[k] = float(std::sin(g2));
  }
  return push;
}

namespace ref {

FlfPixels flf_pixels(const ImageF& grey, const FlfParams& p) {
  const int w = grey.width(), h = grey.height();
  FlfPixels out;
  out.width = w, out.height = h;
  out.label.assign(grey.size(), 0xFFFFu);
  out.grad.assign(2 * grey.size(), 0.0f);
  const double offset = partition_offset(p);
  const int n_fine = 2 * p.n_buckets;
  const double inv_fine = n_fine / (2.0 * kPi);
  const double cos_min = std::cos(2.0 * deg2rad(p.bias_window_deg));
  auto at = [&](int x, int y) { return double(grey(std::clamp(x, 0, w - 1), std::clamp(y, 0, h - 1))); };
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const double gx = ((at(x + 1, y - 1) + 2 * at(x + 1, y) + at(x + 1, y + 1)) -
                         (at(x - 1, y - 1) + 2 * at(x - 1, y) + at(x - 1, y + 1))) / 8.0;
      const double gy = ((at(x - 1, y + 1) + 2 * at(x, y + 1) + at(x + 1, y + 1)) -
                         (at(x - 1, y - 1) + 2 * at(x, y - 1) + at(x + 1, y - 1))) / 8.0;
      const size_t i = size_t(y) * size_t(w) + size_t(x);
      out.grad[2 * i] = float(gx);
      out.grad[2 * i + 1] = float(gy);
      const double m2 = gx * gx + gy * gy;
      bool keep = m2 >= p.mag_thresh * p.mag_thresh && m2 > 0;
      if (keep && p.bias_window_deg > 0) {
        double best = -2;
        for (double b : p.bias_deg) best = std::max(best, std::cos(2.0 * (std::atan2(gy, gx) - deg2rad(b + 90.0))));
        keep = best >= cos_min;
      }
      if (!keep) continue;
      const double t = (std::atan2(gy, gx) - offset) * inv_fine + 2.0 * n_fine;
      const int fine = int(std::floor(t)) % n_fine;
      const uint32_t a = uint32_t(fine >> 1);
      const uint32_t b = p.overlap ? uint32_t(((fine + 1) % n_fine) >> 1) : kFlfNoLabel;
      out.label[i] = a | (b << 8);
    }
  return out;
}

}  // namespace ref

// ---------------------------------------------------------------------------------------------------
// Grouping and fitting.

struct FlfGrouper::Region {
  int32_t count = 0;  // pixels in the connected component
  int32_t votes = 0;
  int16_t x0 = 0, y0 = 0, x1 = 0, y1 = 0;  // bounding box
  int32_t fit = -1;   // index into fits_ once it is a candidate
  // Squared bounding-box diagonal, the "length" that Burns' vote compares.
  int32_t diagonal2() const { return (x1 - x0 + 1) * (x1 - x0 + 1) + (y1 - y0 + 1) * (y1 - y0 + 1); }
};

// Moments of a candidate region over the pixels that voted for it (all of them without overlap);
// coordinates relative to (x0, y0) keep the sums well conditioned.
struct FlfGrouper::Fit {
  int32_t x0 = 0, y0 = 0, n = 0;
  double sw = 0, swx = 0, swy = 0, swxx = 0, swxy = 0, swyy = 0, sgx = 0, sgy = 0;
  double cx = 0, cy = 0, ux = 0, uy = 0, pmin = 0, pmax = 0, swdd = 0;
  bool keep = false;
};

FlfGrouper::FlfGrouper() = default;
FlfGrouper::~FlfGrouper() = default;
FlfGrouper::FlfGrouper(FlfGrouper&&) noexcept = default;
FlfGrouper& FlfGrouper::operator=(FlfGrouper&&) noexcept = default;

namespace {

int32_t find_root(std::vector<int32_t>& parent, int32_t i) {
  while (parent[size_t(i)] != i) {
    parent[size_t(i)] = parent[size_t(parent[size_t(i)])];  // path halving
    i = parent[size_t(i)];
  }
  return i;
}

}  // namespace

void FlfGrouper::run(const FlfPixelView& px, const FlfParams& params, LineSet& out, FlfStats* stats) {
  out.clear();
  const int w = px.width, h = px.height;
  const size_t n = size_t(w) * size_t(h);
  const int partitions = params.overlap ? 2 : 1;
  strong_.clear(), sx_.clear(), sy_.clear();
  for (int p = 0; p < partitions; ++p) {
    if (parent_[p].size() < n) parent_[p].resize(n);
    regions_[p].clear();
  }
  const uint32_t* label = px.label.data();
  const int shift[2] = {0, 8};

  // Pass 1: one raster pass of union-find per partition over 8-connected equal labels. Roots are the
  // smallest index of their component (the earlier root wins), so ids come out in raster order.
  for (int y = 0; y < h; ++y) {
    const size_t row = size_t(y) * size_t(w);
    for (int x = 0; x < w; ++x) {
      const size_t i = row + size_t(x);
      const uint32_t word = label[i];
      if ((word & 0xFFu) == kFlfNoLabel) continue;
      strong_.push_back(int32_t(i));
      sx_.push_back(int16_t(x)), sy_.push_back(int16_t(y));
      for (int p = 0; p < partitions; ++p) {
        auto& parent = parent_[p];
        parent[i] = int32_t(i);
        const uint32_t l = (word >> shift[p]) & 0xFFu;
        auto same = [&](size_t j) {
          const uint32_t wj = label[j];
          return (wj & 0xFFu) != kFlfNoLabel && ((wj >> shift[p]) & 0xFFu) == l;
        };
        auto join = [&](size_t j) {
          const int32_t ri = find_root(parent, int32_t(i)), rj = find_root(parent, int32_t(j));
          if (ri < rj) parent[size_t(rj)] = ri;
          else if (rj < ri) parent[size_t(ri)] = rj;
        };
        // The decision tree of Wu, Otoo & Suzuki (2009) for 8-connectivity: pixels already joined
        // through the rows above need no second union.
        const size_t up = i - size_t(w);
        if (y > 0 && same(up)) {
          join(up);
        } else {
          if (y > 0 && x + 1 < w && same(up + 1)) join(up + 1);
          if (y > 0 && x > 0 && same(up - 1)) join(up - 1);
          else if (x > 0 && same(i - 1)) join(i - 1);
        }
      }
    }
  }
  const size_t ns = strong_.size();

  // Pass 2: compact region ids in raster order of their roots, sizes and bounding boxes. Once every
  // strong pixel knows its root, a root's parent slot is free to hold its id (as -(id + 2)).
  for (int p = 0; p < partitions; ++p) {
    auto& parent = parent_[p];
    auto& regions = regions_[p];
    auto& region_of = region_of_[p];
    region_of.resize(ns);
    for (size_t k = 0; k < ns; ++k) region_of[k] = find_root(parent, strong_[k]);
    for (size_t k = 0; k < ns; ++k)
      if (region_of[k] == strong_[k]) {
        parent[size_t(strong_[k])] = -(int32_t(regions.size()) + 2);
        Region reg;
        reg.x0 = reg.x1 = sx_[k], reg.y0 = reg.y1 = sy_[k];
        regions.push_back(reg);
      }
    for (size_t k = 0; k < ns; ++k) {
      const int32_t id = -parent[size_t(region_of[k])] - 2;
      region_of[k] = id;
      Region& reg = regions[size_t(id)];
      ++reg.count;
      reg.x0 = std::min(reg.x0, sx_[k]), reg.x1 = std::max(reg.x1, sx_[k]);
      reg.y0 = std::min(reg.y0, sy_[k]), reg.y1 = std::max(reg.y1, sy_[k]);
    }
  }

  // Voting (Burns): each pixel votes for the longer of its two regions; a region is kept with at least
  // half of its pixels' votes. Without overlap every region is kept.
  owner_.assign(ns, -1);
  to_b_.assign(partitions == 2 ? ns : 0, 0);
  if (partitions == 2) {
    for (int p = 0; p < 2; ++p) {
      diag_[p].resize(regions_[p].size());
      for (size_t r = 0; r < regions_[p].size(); ++r) diag_[p][r] = regions_[p][r].diagonal2();
    }
    for (size_t k = 0; k < ns; ++k) {
      const int32_t ra = region_of_[0][k], rb = region_of_[1][k];
      to_b_[k] = diag_[1][size_t(rb)] > diag_[0][size_t(ra)];
      ++(to_b_[k] ? regions_[1][size_t(rb)] : regions_[0][size_t(ra)]).votes;
    }
  }
  // Candidates: kept regions that can still reach min_region_px.
  fits_.clear();
  for (int p = 0; p < partitions; ++p)
    for (Region& r : regions_[p]) {
      const bool kept = partitions == 1 || 2 * r.votes >= r.count;
      const int32_t own = partitions == 1 ? r.count : r.votes;
      if (!kept || own < params.min_region_px) continue;
      r.fit = int32_t(fits_.size());
      Fit f;
      f.x0 = r.x0, f.y0 = r.y0;
      fits_.push_back(f);
    }
  for (size_t k = 0; k < ns; ++k) {
    const int p = partitions == 2 && to_b_[k] ? 1 : 0;
    owner_[k] = regions_[p][size_t(region_of_[p][k])].fit;
  }

  // Pass 3: magnitude-weighted moments of each candidate's own pixels.
  for (size_t k = 0; k < ns; ++k) {
    if (owner_[k] < 0) continue;
    Fit& f = fits_[size_t(owner_[k])];
    const size_t i = size_t(strong_[k]);
    const double gx = px.grad[2 * i], gy = px.grad[2 * i + 1];
    const double wgt = std::sqrt(gx * gx + gy * gy);
    const double x = double(sx_[k] - f.x0), y = double(sy_[k] - f.y0);
    ++f.n;
    f.sw += wgt, f.swx += wgt * x, f.swy += wgt * y;
    f.swxx += wgt * x * x, f.swxy += wgt * x * y, f.swyy += wgt * y * y;
    f.sgx += gx, f.sgy += gy;
  }
  for (Fit& f : fits_) {
    if (f.n < params.min_region_px || f.sw <= 0) continue;
    f.keep = true;
    f.cx = f.swx / f.sw, f.cy = f.swy / f.sw;
    double angle;
    if (params.fit == FlfFit::PrincipalAxis) {
      const double a = f.swxx / f.sw - f.cx * f.cx, b = f.swxy / f.sw - f.cx * f.cy, c = f.swyy / f.sw - f.cy * f.cy;
      angle = 0.5 * std::atan2(2.0 * b, a - c);
    } else {
      angle = std::atan2(f.sgy, f.sgx) + 0.5 * kPi;
    }
    f.ux = std::cos(angle), f.uy = std::sin(angle);
    // Bright side (the mean gradient points to it) on the left, (uy, -ux), so polarity is +1.
    if (f.sgx * f.uy - f.sgy * f.ux < 0) f.ux = -f.ux, f.uy = -f.uy;
    f.pmin = 1e300, f.pmax = -1e300, f.swdd = 0;
  }
  // Pass 4: extent along the line and perpendicular residual.
  for (size_t k = 0; k < ns; ++k) {
    if (owner_[k] < 0) continue;
    Fit& f = fits_[size_t(owner_[k])];
    if (!f.keep) continue;
    const size_t i = size_t(strong_[k]);
    const double x = double(sx_[k] - f.x0) - f.cx, y = double(sy_[k] - f.y0) - f.cy;
    const double t = x * f.ux + y * f.uy, d = x * f.uy - y * f.ux;
    f.pmin = std::min(f.pmin, t), f.pmax = std::max(f.pmax, t);
    const double gx = px.grad[2 * i], gy = px.grad[2 * i + 1];
    f.swdd += std::sqrt(gx * gx + gy * gy) * d * d;
  }
  for (const Fit& f : fits_) {
    if (!f.keep) continue;
    const double len = f.pmax - f.pmin;
    if (len < params.min_length_px || len <= 0) continue;
    const double ox = f.x0 + f.cx, oy = f.y0 + f.cy;
    Line l = make_line(ox + f.pmin * f.ux, oy + f.pmin * f.uy, ox + f.pmax * f.ux, oy + f.pmax * f.uy, 1);
    l.contrast = float(f.sw / f.n);
    l.residual = float(std::sqrt(f.swdd / f.sw));
    l.width = float(f.n / (len + 1.0));
    l.pixels = f.n;
    out.push_back(l);
  }
  std::stable_sort(out.begin(), out.end(), [](const Line& a, const Line& b) { return a.length > b.length; });
  if (stats) *stats = {int(ns), int(regions_[0].size() + (partitions == 2 ? regions_[1].size() : 0)), int(out.size())};
}

LineSet detect_lines_cpu(const ImageU8& image, const FlfParams& params, FlfStats* stats) {
  params.validate();
  if (image.width() > 16384 || image.height() > 16384)
    throw InputError(fmt::format("FLF: image {}x{} is larger than 16384 on a side", image.width(), image.height()));
  const ImageF grey = vision::ref::u8_to_float(image.pixels(), image.width(), image.height(), image.width(),
                                                vision::PixelFormat::Grey);
  const FlfPixels px = ref::flf_pixels(grey, params);
  FlfGrouper grouper;
  LineSet out;
  grouper.run(px.view(), params, out, stats);
  return out;
}

// ---------------------------------------------------------------------------------------------------
// The per-pixel stage on the GPU.

struct FlfGpu::Impl {
  gpu::Kernel kernel;
  int max_w, max_h;
  gpu::StagedBuffer label, grad;  // out
  int w = 0, h = 0;               // the last recorded frame's size

  Impl(gpu::Context& c, int mw, int mh)
      : kernel(c, gpu::KernelDesc{.shader = gpu::ShaderId::flf_label, .buffers = 3, .push_bytes = sizeof(FlfPush)}),
        max_w(mw), max_h(mh), label(c, size_t(mw) * size_t(mh) * 4, gpu::MemoryUse::Readback),
        grad(c, size_t(mw) * size_t(mh) * 8, gpu::MemoryUse::Readback) {}
};

FlfGpu::FlfGpu(gpu::Context& ctx, int max_width, int max_height) {
  if (max_width < 1 || max_height < 1 || max_width > 16384 || max_height > 16384)
    throw InputError(fmt::format("FLF detector: image size {}x{} out of range [1, 16384]", max_width, max_height));
  impl_ = std::make_unique<Impl>(ctx, max_width, max_height);
}

FlfGpu::~FlfGpu() = default;

int FlfGpu::max_width() const { return impl_->max_w; }
int FlfGpu::max_height() const { return impl_->max_h; }

void FlfGpu::record(gpu::CommandList& cmd, const gpu::Buffer& grey, int width, int height, const FlfParams& params) {
  Impl& m = *impl_;
  m.w = width, m.h = height;
  const size_t n = size_t(width) * size_t(height);
  cmd.dispatch(m.kernel, {grey, m.label.device(), m.grad.device()},
               gpu::CommandList::cover(m.kernel, uint32_t(width), uint32_t(height)), flf_push(params, width, height));
  gpu::StagedBuffer::record_readbacks(cmd, {{&m.label, n * 4}, {&m.grad, n * 8}});
}

FlfPixelView FlfGpu::pixels() const {
  const Impl& m = *impl_;
  const size_t n = size_t(m.w) * size_t(m.h);
  return {m.w, m.h, m.label.view<const uint32_t>().first(n), m.grad.view<const float>().first(2 * n)};
}

void FlfGpu::read(FlfPixels& out) const {
  const FlfPixelView v = pixels();
  out.width = v.width, out.height = v.height;
  out.label.assign(v.label.begin(), v.label.end());
  out.grad.assign(v.grad.begin(), v.grad.end());
}

// ---------------------------------------------------------------------------------------------------
// GPU detector.

struct FlfDetector::Impl {
  vision::ImageOps ops;
  FlfGpu stage;
  gpu::StagedBuffer src;  // the 8-bit image in
  gpu::Buffer grey;
  gpu::FrameRing ring;

  Impl(gpu::Context& c, int mw, int mh)
      : ops(c, gpu::Build::Deferred), stage(c, mw, mh),
        src(c, gpu::round4(size_t(mw) * size_t(mh)), gpu::MemoryUse::Upload), grey(c, vision::float_bytes(mw, mh)),
        ring(c, 1) {
    // Of ImageOps, only the grey conversions detect() records: one pixel and four pixels per invocation
    // (an image of any width up to the maximum may come).
    gpu::KernelPlan plan;
    gpu::CommandList dry(plan);
    for (int w : {1, 4}) ops.to_float(dry, vision::PixelFormat::Grey, src.device(), w, grey, w, 1);
    gpu::build_kernels(c, ops.kernels(), &plan);
  }
};

FlfDetector::FlfDetector(gpu::Context& ctx, const FlfParams& params, int max_width, int max_height)
    : params_(params) {
  params_.validate();
  impl_ = std::make_unique<Impl>(ctx, max_width, max_height);
}

FlfDetector::~FlfDetector() = default;

FlfPixelView FlfDetector::pixels() const { return impl_->stage.pixels(); }

Expected<> FlfDetector::detect(const ImageU8& image, LineSet& out, FlfStats* stats) {
  using Clock = std::chrono::steady_clock;
  const auto t0 = Clock::now();
  Impl& m = *impl_;
  const int w = image.width(), h = image.height();
  if (w < 1 || h < 1 || w > m.stage.max_width() || h > m.stage.max_height())
    return fail("FLF: image {}x{} exceeds the detector's {}x{}", w, h, m.stage.max_width(), m.stage.max_height());
  const size_t n = size_t(w) * size_t(h);
  std::memcpy(m.src.host(), image.data(), n);

  auto slot = m.ring.begin();
  if (!slot) return std::unexpected(slot.error());
  gpu::CommandList& cmd = (*slot)->cmd();
  gpu::StagedBuffer::record_uploads(cmd, {{&m.src, gpu::round4(n)}});
  m.ops.to_float(cmd, vision::PixelFormat::Grey, m.src.device(), w, m.grey, w, h);
  // grey written by the conversion, read by the labelling
  cmd.barrier(gpu::Hazard::ComputeToCompute);
  m.stage.record(cmd, m.grey, w, h, params_);
  if (auto r = m.ring.submit(**slot); !r) return std::unexpected(r.error());
  if (auto r = m.ring.wait(**slot); !r) return std::unexpected(r.error());
  const auto t1 = Clock::now();
  grouper_.run(pixels(), params_, out, stats);
  const auto t2 = Clock::now();
  gpu_ms_ = std::chrono::duration<double, std::milli>(t1 - t0).count();
  group_ms_ = std::chrono::duration<double, std::milli>(t2 - t1).count();
  return {};
}

}  // namespace mrnav::match
