#include "mrnav/vision/tvl1.hpp"

#include <algorithm>
#include <bit>
#include <cstring>
#include <iterator>

#include <fmt/core.h>

#include "mrnav/core/error.hpp"
#include "mrnav/core/time.hpp"

namespace mrnav::vision {

using gpu::Buffer;
using gpu::CommandList;
using gpu::Hazard;
using gpu::KernelDesc;
using gpu::ShaderId;

namespace {

// Workgroups of the per-pixel kernels: 32 wide rows keep each SIMD batch of a CPU device (lavapipe) on
// consecutive pixels; 256 invocations.
constexpr std::array<uint32_t, 3> kLocal2d{32, 8, 1};
constexpr std::array<uint32_t, 3> kLocal1d{256, 1, 1};  // reductions (a power of two)
// tvl1_solve_small.comp: one workgroup per small level (a power of two; on lavapipe each 8 invocations
// are one coroutine at every barrier, so fewer is cheaper as long as the level keeps them busy).
constexpr std::array<uint32_t, 3> kLocalSmall{16, 8, 1};
// The four-pixel steps' shapes (TvL1Ops::quad_shape), widest first, each of kLocal2d's invocations.
constexpr std::array<std::array<uint32_t, 3>, TvL1Ops::kQuadShapes> kQuadLocal{
    {{64, 4, 1}, {32, 8, 1}, {16, 16, 1}, {8, 32, 1}}};
// tvl1_primal.comp writes one partial sum per subgroup into invocations / 4 slots per workgroup.
constexpr uint32_t kPartialSlots = kLocal2d[0] * kLocal2d[1] / 4;
static_assert([] {
  for (const auto& q : kQuadLocal)
    if (q[0] * q[1] * q[2] != kLocal2d[0] * kLocal2d[1] * kLocal2d[2]) return false;
  return true;
}());

Buffer floats(gpu::Context& ctx, LevelSize s, int channels = 1) {
  return Buffer(ctx, float_bytes(s.width, s.height) * vk::DeviceSize(channels));
}

}  // namespace

TvL1Ops::TvL1Ops(gpu::Context& ctx, Interp interp, bool border_mask, int median_radius, gpu::Build build)
    : median_radius_(median_radius) {
  // The stopping rule's per-subgroup sums (tvl1_primal.comp) need subgroup arithmetic in compute shaders
  // (every desktop GPU and lavapipe have it) and subgroups of at least 4 invocations.
  const auto chain =
      ctx.physical_device().getProperties2<vk::PhysicalDeviceProperties2, vk::PhysicalDeviceSubgroupProperties>();
  const auto& sub = chain.get<vk::PhysicalDeviceSubgroupProperties>();
  if (!(sub.supportedStages & vk::ShaderStageFlagBits::eCompute) ||
      !(sub.supportedOperations & vk::SubgroupFeatureFlagBits::eArithmetic) || sub.subgroupSize < 4)
    throw Error(fmt::format("TV-L1: {} lacks subgroup arithmetic in compute shaders (subgroup size {})",
                            ctx.device_name(), sub.subgroupSize));
  const bool bicubic = interp == Interp::Bicubic;
  // Every kernel of the chosen interpolation and median, declared; built side by side (gpu::build_kernels)
  // now or, deferred, those the owner's plan dispatches.
  auto add = [&](gpu::Kernel& target, ShaderId id, uint32_t buffers, uint32_t push, std::array<uint32_t, 3> local,
                 std::vector<gpu::SpecValue> spec = {}) {
    target = gpu::Kernel::declare(ctx, KernelDesc{.shader = id, .buffers = buffers, .push_bytes = push,
                                                  .local_size = local, .spec = std::move(spec)});
  };
  for (int check = 0; check < 2; ++check)
    add(primal_[check], ShaderId::tvl1_primal, 4, sizeof(Tvl1PrimalPush), kLocal2d, {check == 1});
  add(dual_, ShaderId::tvl1_dual, 3, sizeof(Tvl1DualPush), kLocal2d);
  for (size_t q = 0; q < kQuadShapes; ++q) {
    for (int check = 0; check < 2; ++check)
      add(primal_quad_[q][check], ShaderId::tvl1_primal_quad, 4, sizeof(Tvl1PrimalPush), kQuadLocal[q], {check == 1});
    add(dual_quad_[q], ShaderId::tvl1_dual_quad, 3, sizeof(Tvl1DualPush), kQuadLocal[q]);
    add(dual_primal_quad_[q], ShaderId::tvl1_dual_primal_quad, 5, sizeof(Tvl1DualPrimalPush), kQuadLocal[q]);
    add(gradient_quad_[q], ShaderId::tvl1_gradient_quad, 2, sizeof(SizePush), kQuadLocal[q]);
  }
  add(dual_primal_, ShaderId::tvl1_dual_primal, 5, sizeof(Tvl1DualPrimalPush), kLocal2d);
  add(warp_, ShaderId::tvl1_warp, 4, sizeof(SizePush), kLocal2d, {bicubic, border_mask});
  add(warp_primal_, ShaderId::tvl1_warp_primal, 5, sizeof(Tvl1PrimalPush), kLocal2d, {bicubic, border_mask});
  add(gradient_, ShaderId::tvl1_gradient, 2, sizeof(SizePush), kLocal2d);
  add(gate_, ShaderId::tvl1_gate, 3, sizeof(Tvl1GatePush), kLocal1d);
  for (int f = 0; f < 2; ++f)
    add(minmax_[f], ShaderId::tvl1_minmax, 4, sizeof(Tvl1CountPush), kLocal1d, {f == 1});
  if (median_radius > 0) {
    add(median_, ShaderId::tvl1_median, 2, sizeof(SizePush), kLocal2d, {int32_t{median_radius}});
    add(median_quad_, ShaderId::tvl1_median_quad, 2, sizeof(SizePush), kLocal2d, {int32_t{median_radius}});
    add(dual_median_, ShaderId::tvl1_dual_median, 4, sizeof(Tvl1DualPush), kLocal2d, {int32_t{median_radius}});
    add(dual_median_quad_, ShaderId::tvl1_dual_median_quad, 4, sizeof(Tvl1DualPush), kLocal2d, {int32_t{median_radius}});
  }
  add(upsample_u_, ShaderId::tvl1_upsample_flow, 2, sizeof(ResamplePush), kLocal2d, {bicubic});
  for (int half = 0; half < 2; ++half)
    add(upsample_state_[half], ShaderId::tvl1_upsample_state, 4, sizeof(ResamplePush), kLocal2d, {bicubic, half == 1});
  add(unpack_, ShaderId::tvl1_unpack, 3, sizeof(Tvl1CountPush), kLocal1d);
  add(unpack_quad_, ShaderId::tvl1_unpack_quad, 3, sizeof(Tvl1CountPush), kLocal1d);
  add(solve_small_, ShaderId::tvl1_solve_small, 4, sizeof(Tvl1SolveSmallPush), kLocalSmall);
  for (int output = 0; output < 2; ++output)
    add(texture_[output], ShaderId::tvl1_texture, 3, sizeof(Tvl1TexturePush), kLocal2d, {output == 1});
  for (int axis = 0; axis < 2; ++axis)
    for (int affine = 0; affine < 2; ++affine)
      add(blur_[axis][affine], ShaderId::blur_1d, 4, sizeof(BlurPush), kLocal2d, {int32_t{axis}, affine == 1, false});
  if (build == gpu::Build::Now) gpu::build_kernels(ctx, kernels());
}

template <class Self, class F>
void TvL1Ops::each_kernel(Self& self, F&& f) {
  auto add = [&](auto& k) {
    if (k.declared()) f(k);  // the median's only with a median radius
  };
  for (size_t q = 0; q < kQuadShapes; ++q) {
    for (auto& k : self.primal_quad_[q]) add(k);
    add(self.dual_quad_[q]), add(self.dual_primal_quad_[q]), add(self.gradient_quad_[q]);
  }
  for (auto& k : self.primal_) add(k);
  for (auto* k : {&self.dual_, &self.dual_primal_, &self.warp_, &self.warp_primal_, &self.gradient_, &self.gate_,
                  &self.median_, &self.median_quad_, &self.dual_median_, &self.dual_median_quad_, &self.upsample_u_,
                  &self.unpack_, &self.unpack_quad_, &self.solve_small_})
    add(*k);
  for (auto& k : self.minmax_) add(k);
  for (auto& k : self.upsample_state_) add(k);
  for (auto& row : self.blur_)
    for (auto& k : row) add(k);
  for (auto& k : self.texture_) add(k);
}

std::vector<gpu::Kernel*> TvL1Ops::kernels() {
  std::vector<gpu::Kernel*> out;
  each_kernel(*this, [&](gpu::Kernel& k) { out.push_back(&k); });
  return out;
}

size_t TvL1Ops::built(ShaderId shader) const {
  size_t n = 0;
  each_kernel(*this, [&](const gpu::Kernel& k) { n += k.built() && k.shader() == shader; });
  return n;
}

size_t TvL1Ops::built() const {
  size_t n = 0;
  each_kernel(*this, [&](const gpu::Kernel& k) { n += k.built(); });
  return n;
}

std::array<uint32_t, 3> TvL1Ops::local_size() { return kLocal2d; }
uint32_t TvL1Ops::partial_slots() { return kPartialSlots; }

gpu::Groups TvL1Ops::groups(int width, int height) const {
  return CommandList::cover(primal_[0], uint32_t(width), uint32_t(height));
}

size_t TvL1Ops::quad_shape(int width, int height) {
  const uint64_t cols = (uint64_t(width) + 3) / 4, rows = uint64_t(height);
  const auto padded = [&](const std::array<uint32_t, 3>& l) {
    return (cols + l[0] - 1) / l[0] * l[0] * ((rows + l[1] - 1) / l[1] * l[1]);
  };
  size_t best = 0;
  for (size_t q = 1; q < kQuadShapes; ++q)
    if (padded(kQuadLocal[q]) < padded(kQuadLocal[best])) best = q;
  return best;
}

gpu::Groups TvL1Ops::step_groups(int width, int height) const {
  if (!four_wide(width)) return groups(width, height);
  return CommandList::cover(dual_quad_[quad_shape(width, height)], (uint32_t(width) + 3) / 4, uint32_t(height));
}

vk::DeviceSize TvL1Ops::partials_count(int width, int height) {
  // The most workgroups any shape of the steps takes at this size.
  const auto count = [](uint32_t cols, uint32_t rows, const std::array<uint32_t, 3>& l) {
    return vk::DeviceSize((cols + l[0] - 1) / l[0]) * vk::DeviceSize((rows + l[1] - 1) / l[1]);
  };
  vk::DeviceSize most = count(uint32_t(width), uint32_t(height), kLocal2d);
  for (const auto& l : kQuadLocal) most = std::max(most, count((uint32_t(width) + 3) / 4, uint32_t(height), l));
  return most * kPartialSlots;
}

void TvL1Ops::joint_range(CommandList& cmd, const Buffer& a, const Buffer& b, int n, const Buffer& range_partials,
                          const Buffer& range) const {
  const uint32_t groups = std::min(kRangeGroups, (uint32_t(n) + kLocal1d[0] - 1) / kLocal1d[0]);
  cmd.dispatch(minmax_[0], {a, b, range_partials, range}, {groups, 1, 1}, Tvl1CountPush{n});
  // per-workgroup (min, max) written, read by the final reduction
  cmd.barrier(Hazard::ComputeToCompute);
  cmd.dispatch(minmax_[1], {a, b, range_partials, range}, {1, 1, 1}, Tvl1CountPush{int32_t(groups)});
}

void TvL1Ops::blur(CommandList& cmd, int axis, const GaussianTaps& taps, const Buffer& src, const Buffer& dst,
                   int width, int height, const Buffer* range) const {
  const gpu::Kernel& k = blur_[axis][range ? 1 : 0];
  // Without the normalisation the range binding is unused; any buffer fills it.
  cmd.dispatch(k, {src, dst, taps.buffer(), range ? *range : taps.buffer()},
               ImageOps::blur_groups(k, axis, width, height, false), BlurPush{width, height, taps.radius()});
}

void TvL1Ops::gradient(CommandList& cmd, const Buffer& image, const Buffer& sampled, int width, int height) const {
  if (width % 4 == 0) {  // four pixels per invocation (tvl1_gradient_quad.comp), in the steps' shapes
    const gpu::Kernel& k = gradient_quad_[quad_shape(width, height)];
    cmd.dispatch(k, {image, sampled}, CommandList::cover(k, uint32_t(width) / 4, uint32_t(height)),
                 SizePush{width, height});
    return;
  }
  cmd.dispatch(gradient_, {image, sampled}, groups(width, height), SizePush{width, height});
}

void TvL1Ops::warp_terms(CommandList& cmd, const Buffer& i0, const Buffer& i1, const Buffer& u, const Buffer& terms,
                         int width, int height) const {
  cmd.dispatch(warp_, {i0, i1, u, terms}, groups(width, height), SizePush{width, height});
}

void TvL1Ops::warp_primal(CommandList& cmd, const Buffer& i0, const Buffer& i1, const Buffer& u, const Buffer& p,
                          const Buffer& terms, int width, int height, double lambda, double theta) const {
  cmd.dispatch(warp_primal_, {i0, i1, u, p, terms}, groups(width, height),
               Tvl1PrimalPush{width, height, static_cast<float>(lambda * theta), static_cast<float>(theta)});
}

void TvL1Ops::primal(CommandList& cmd, const Buffer& u, const Buffer& p, const Buffer& terms, const Buffer& partials,
                     int width, int height, double lambda, double theta, bool check, const Indirect* indirect) const {
  const Tvl1PrimalPush push{width, height, static_cast<float>(lambda * theta), static_cast<float>(theta)};
  const gpu::Kernel& k = (four_wide(width) ? primal_quad_[quad_shape(width, height)] : primal_)[check ? 1 : 0];
  if (indirect) cmd.dispatch_indirect(k, {u, p, terms, partials}, *indirect->args, indirect->offset, push);
  else cmd.dispatch(k, {u, p, terms, partials}, step_groups(width, height), push);
}

void TvL1Ops::dual(CommandList& cmd, const Buffer& u, const Buffer& p, int width, int height, double tau,
                   double theta, const Indirect* indirect, const Buffer* p_out) const {
  const Tvl1DualPush push{width, height, static_cast<float>(tau / theta)};
  // In place: p twice, read as a texel buffer, written as a storage buffer (see tvl1_dual.comp).
  const Buffer& out = p_out ? *p_out : p;
  const gpu::Kernel& k = four_wide(width) ? dual_quad_[quad_shape(width, height)] : dual_;
  if (indirect) cmd.dispatch_indirect(k, {u, p, out}, *indirect->args, indirect->offset, push);
  else cmd.dispatch(k, {u, p, out}, step_groups(width, height), push);
}

void TvL1Ops::dual_primal(CommandList& cmd, const Buffer& u_in, const Buffer& p_in, const Buffer& terms,
                          const Buffer& u_out, const Buffer& p_out, int width, int height, double lambda, double theta,
                          double tau) const {
  const Tvl1DualPrimalPush push{width, height, static_cast<float>(lambda * theta), static_cast<float>(theta),
                                static_cast<float>(tau / theta)};
  const gpu::Kernel& k = four_wide(width) ? dual_primal_quad_[quad_shape(width, height)] : dual_primal_;
  cmd.dispatch(k, {u_in, p_in, terms, u_out, p_out}, step_groups(width, height), push);
}

void TvL1Ops::gate(CommandList& cmd, const Buffer& partials, const Buffer& args, const Buffer& counters,
                   const Tvl1GatePush& push) const {
  cmd.dispatch(gate_, {partials, args, counters}, {1, 1, 1}, push);
}

void TvL1Ops::solve_small(CommandList& cmd, const Buffer& u, const Buffer& p, const Buffer& terms,
                          const Buffer& counters, const Tvl1SolveSmallPush& push) const {
  cmd.dispatch(solve_small_, {u, p, terms, counters}, {1, 1, 1}, push);
}

void TvL1Ops::median(CommandList& cmd, const Buffer& src, const Buffer& dst, int width, int height) const {
  if (median_radius_ <= 0) throw Error("TvL1Ops::median: built without a median radius");
  const SizePush push{width, height};
  if (four_wide(width))  // a 2x2 block per invocation (tvl1_median_quad.comp)
    cmd.dispatch(median_quad_, {src, dst},
                 CommandList::cover(median_quad_, uint32_t(width) / 2, (uint32_t(height) + 1) / 2), push);
  else
    cmd.dispatch(median_, {src, dst}, CommandList::cover(median_, uint32_t(width), uint32_t(height)), push);
}

void TvL1Ops::dual_median(CommandList& cmd, const Buffer& u, const Buffer& p, const Buffer& p_out,
                          const Buffer& u_med, int width, int height, double tau, double theta) const {
  if (median_radius_ <= 0) throw Error("TvL1Ops::dual_median: built without a median radius");
  if (&u_med == &u) throw Error("TvL1Ops::dual_median: the median cannot be written over its input");
  // p read as a texel buffer, written as a storage buffer (see tvl1_dual_median.comp)
  const Tvl1DualPush push{width, height, static_cast<float>(tau / theta)};
  if (four_wide(width))  // a 2x2 block per invocation (tvl1_dual_median_quad.comp)
    cmd.dispatch(dual_median_quad_, {u, p, p_out, u_med},
                 CommandList::cover(dual_median_quad_, uint32_t(width) / 2, (uint32_t(height) + 1) / 2), push);
  else
    cmd.dispatch(dual_median_, {u, p, p_out, u_med}, groups(width, height), push);
}

void TvL1Ops::upsample(CommandList& cmd, const Buffer& src, int src_width, int src_height, const Buffer& dst,
                       int dst_width, int dst_height, float gain) const {
  cmd.dispatch(upsample_u_, {src, dst}, CommandList::cover(upsample_u_, uint32_t(dst_width), uint32_t(dst_height)),
               ResamplePush{src_width, src_height, dst_width, dst_height, float(src_width) / float(dst_width),
                            float(src_height) / float(dst_height), gain});
}

void TvL1Ops::upsample_state(CommandList& cmd, const Buffer& src_u, const Buffer& src_p, int src_width,
                             int src_height, const Buffer& dst_u, const Buffer& dst_p, int dst_width, int dst_height,
                             float gain) const {
  const bool half = dst_width == 2 * src_width && dst_height == 2 * src_height;
  const gpu::Kernel& k = upsample_state_[half];
  cmd.dispatch(k, {src_u, src_p, dst_u, dst_p},
               half ? CommandList::cover(k, uint32_t(src_width), uint32_t(src_height))
                    : CommandList::cover(k, uint32_t(dst_width), uint32_t(dst_height)),
               ResamplePush{src_width, src_height, dst_width, dst_height, float(src_width) / float(dst_width),
                            float(src_height) / float(dst_height), gain});
}

void TvL1Ops::texture_step(CommandList& cmd, const Buffer& f, const Buffer& q_in, const Buffer& q_out, int width,
                           int height, double theta, double tau) const {
  cmd.dispatch(texture_[0], {f, q_in, q_out}, groups(width, height),
               Tvl1TexturePush{width, height, float(theta), float(tau / theta), 0.0f});
}

void TvL1Ops::texture_output(CommandList& cmd, const Buffer& f, const Buffer& q, const Buffer& out, int width,
                             int height, double theta, double alpha) const {
  cmd.dispatch(texture_[1], {f, q, out}, groups(width, height),
               Tvl1TexturePush{width, height, float(theta), 0.0f, float(alpha)});
}

void TvL1Ops::unpack(CommandList& cmd, const Buffer& src, const Buffer& u, const Buffer& v, int n) const {
  if (n % 4 == 0)  // four pixels per invocation (tvl1_unpack_quad.comp)
    cmd.dispatch(unpack_quad_, {src, u, v}, CommandList::cover(unpack_quad_, uint32_t(n) / 4), Tvl1CountPush{n});
  else
    cmd.dispatch(unpack_, {src, u, v}, CommandList::cover(unpack_, uint32_t(n)), Tvl1CountPush{n});
}

// ---------------------------------------------------------------------------------------------------

TvL1Flow::TvL1Flow(gpu::Context& ctx, const ImageOps& ops, int width, int height, const TvL1Params& params,
                   gpu::Build build)
    : ctx_(ctx), ops_(ops), params_((params.validate(), params)),
      tvl1_(ctx, params.interp, params.border_mask, params.median_radius, gpu::Build::Deferred),
      zoom_taps_(ctx, ref::zoom_sigma(params.zoom)), identity_taps_(ctx, 1.0, 0) {
  if (width <= 0 || height <= 0) throw InputError(fmt::format("TV-L1: empty image size {}x{}", width, height));
  sizes_ = pyramid_sizes(width, height, params_);
  if (params_.presmooth_sigma > 0) presmooth_.emplace(ctx, params_.presmooth_sigma);

  for (auto& p : pyramid_)
    for (const LevelSize& s : sizes_) {
      p.image.push_back(floats(ctx, s));
      p.sampled.push_back(floats(ctx, s, 4));
    }
  for (const LevelSize& s : sizes_) level_.push_back(Level{floats(ctx, s, 2), floats(ctx, s, 4)});
  terms_ = floats(ctx, sizes_[0], 4);
  tmp_a_ = floats(ctx, sizes_[0]);
  tmp_b_ = floats(ctx, sizes_[0]);
  median_tmp_ = floats(ctx, sizes_[0], 2);
  // Fused steps (fixed schedules, levels of at most kFusedLevelPixels) ping-pong with these.
  const auto fused = std::find_if(sizes_.begin(), sizes_.end(),
                                  [](const LevelSize& l) { return l.pixels() <= TvL1Ops::kFusedLevelPixels; });
  if (params_.check_every == 0 && fused != sizes_.end()) {
    swap_u_ = floats(ctx, *fused, 2);
    swap_p_ = floats(ctx, *fused, 4);
  }
  out_u_ = floats(ctx, sizes_[0]);
  out_v_ = floats(ctx, sizes_[0]);
  partials_ = Buffer(ctx, TvL1Ops::partials_count(width, height) * sizeof(float));
  // Slots of subgroups that do not exist on this device are summed too: they must stay 0.
  std::vector<float> zeros(partials_.bytes() / sizeof(float), 0.0f);
  gpu::upload(ctx, partials_, std::span<const float>(zeros));
  args_ = Buffer(ctx, sizes_.size() * 4 * sizeof(uint32_t));
  int warps = 0;
  for (int s = 0; s < levels(); ++s) warps += params_.warps_at(s);
  counters_ = Buffer(ctx, size_t(std::max(warps, 1)) * sizeof(uint32_t));
  range_partials_ = Buffer(ctx, 2 * TvL1Ops::kRangeGroups * sizeof(float));
  range_ = Buffer(ctx, 2 * sizeof(float));
  const float identity[2] = {0.0f, 1.0f};
  gpu::upload(ctx, range_, identity, sizeof(identity));
  if (params_.texture)
    for (int k = 0; k < 2; ++k) {
      texture_[k] = floats(ctx, sizes_[0]);
      texture_q_[k] = floats(ctx, sizes_[0], 2);
    }
  if (build == gpu::Build::Now) {
    // A pair and a stream of three frames (the first, the cold and the warm-started flow), recorded dry:
    // what they dispatch is what these parameters and this size use.
    gpu::KernelPlan plan;
    gpu::CommandList dry(plan);
    record_pair(dry, tmp_a_, tmp_b_);
    for (int f = 0; f < 3; ++f) record_frame(dry, tmp_a_);
    reset_stream();
    current_ = 1;
    const std::vector<gpu::Kernel*> own = tvl1_.kernels();
    for (const gpu::Kernel* k : plan.kernels)
      if (!k->built() && std::ranges::find(own, k) == own.end())
        throw Error(fmt::format("TV-L1: ImageOps kernel {} is not built (its owner deferred it)", k->name()));
    gpu::build_kernels(ctx, own, &plan);
  }
}

TvL1Flow::~TvL1Flow() = default;

uint32_t TvL1Flow::max_dispatches() const {
  const uint32_t n = static_cast<uint32_t>(levels());
  uint32_t count = 5 + 2 * (1 + 2 + 3 * n + n);  // range, unpack, then per frame: normalise, presmooth, zoom, gradients
  for (int s = 0; s < levels(); ++s) {
    const uint32_t it = static_cast<uint32_t>(params_.iterations_at(s));
    const uint32_t gates = params_.check_every > 0 ? 2 + it / uint32_t(params_.check_every) : 0;
    count += 2 + static_cast<uint32_t>(params_.warps_at(s)) * (1 + 2 * it + gates + 1);
  }
  if (params_.texture) count += 2 * (static_cast<uint32_t>(params_.texture_iterations) + 1);  // two frames
  return count;
}

void TvL1Flow::record_pyramid(CommandList& cmd, int slot, const Buffer& frame, bool normalized, bool gradients) {
  Pyramid& p = pyramid_[size_t(slot)];
  const int w = sizes_[0].width, h = sizes_[0].height;
  const Buffer* range = normalized ? &range_ : nullptr;
  // scratch and this slot's levels were read by earlier work (the other frame's pyramid, a previous
  // solve), and are written now
  cmd.barrier(Hazard::ComputeToCompute);
  if (presmooth_) {
    // The first pass also normalises (the taps sum to 1, so blur and affine map commute).
    tvl1_.blur(cmd, 0, *presmooth_, frame, tmp_b_, w, h, range);
    // tmp_b written by the horizontal pass, read by the vertical pass
    cmd.barrier(Hazard::ComputeToCompute);
    tvl1_.blur(cmd, 1, *presmooth_, tmp_b_, p.image[0], w, h);
  } else if (range) {
    // A one-tap "blur" is the normalisation alone.
    tvl1_.blur(cmd, 0, identity_taps_, frame, p.image[0], w, h, range);
  } else {
    // the frame written by earlier shaders, read by this copy
    cmd.barrier(Hazard::ComputeToTransfer);
    cmd.copy(frame, p.image[0], float_bytes(w, h));
    // level 0 written by the copy, read by the pyramid shaders
    cmd.barrier(Hazard::TransferToCompute);
  }
  for (int s = 1; s < levels(); ++s) {
    const LevelSize a = sizes_[size_t(s - 1)], b = sizes_[size_t(s)];
    // level s-1 written (blur or resample), read by the zoom step
    cmd.barrier(Hazard::ComputeToCompute);
    ops_.zoom_out(cmd, zoom_taps_, p.image[size_t(s - 1)], tmp_a_, tmp_b_, p.image[size_t(s)], a.width, a.height,
                  b.width, b.height, params_.zoom);
  }
  if (!gradients) return;
  // every level written, read by the gradients
  cmd.barrier(Hazard::ComputeToCompute);
  for (int s = 0; s < levels(); ++s)
    tvl1_.gradient(cmd, p.image[size_t(s)], p.sampled[size_t(s)], sizes_[size_t(s)].width, sizes_[size_t(s)].height);
}

const Buffer& TvL1Flow::record_texture(CommandList& cmd, const Buffer& frame, int k) {
  const int w = width(), h = height();
  // the dual's buffers and the texture were read by earlier work (a previous frame), and are written now
  cmd.barrier(Hazard::ComputeToTransfer);
  cmd.fill(texture_q_[0], 0);
  // q = 0 written by the fill, read by the first projection step
  cmd.barrier(Hazard::TransferToCompute);
  const int n = params_.texture_iterations;
  for (int it = 0; it < n; ++it) {
    tvl1_.texture_step(cmd, frame, texture_q_[it % 2], texture_q_[(it + 1) % 2], w, h, params_.texture_theta,
                       TvL1Params::kTextureTau);
    // q written by this step, read by the next (which writes the buffer this one read)
    cmd.barrier(Hazard::ComputeToCompute);
  }
  tvl1_.texture_output(cmd, frame, texture_q_[n % 2], texture_[k], w, h, params_.texture_theta,
                       params_.texture_alpha);
  // the texture written, read by the joint range or the pyramid
  cmd.barrier(Hazard::ComputeToCompute);
  return texture_[k];
}

void TvL1Flow::record_pair(CommandList& cmd, const Buffer& frame0, const Buffer& frame1) {
  stream_frames_ = 0;
  stream_flow_ = false;
  current_ = 1;
  const Buffer& i0 = params_.texture ? record_texture(cmd, frame0, 0) : frame0;
  const Buffer& i1 = params_.texture ? record_texture(cmd, frame1, 1) : frame1;
  if (params_.normalize) {
    tvl1_.joint_range(cmd, i0, i1, width() * height(), range_partials_, range_);
    // {lo, gain} written, read by the normalisation of both frames
    cmd.barrier(Hazard::ComputeToCompute);
  }
  record_pyramid(cmd, 0, i0, params_.normalize, false);
  record_pyramid(cmd, 1, i1, params_.normalize, true);
  cmd.mark("pyramid");
  record_solve(cmd, false);
  cmd.mark("flow");
}

bool TvL1Flow::record_frame(CommandList& cmd, const Buffer& input) {
  const int slot = stream_frames_ == 0 ? 1 : 1 - current_;
  const Buffer& frame = params_.texture ? record_texture(cmd, input, 0) : input;
  record_pyramid(cmd, slot, frame, false, true);
  current_ = slot;
  cmd.mark("pyramid");
  if (stream_frames_++ == 0) {
    stream_flow_ = false;
    return false;
  }
  record_solve(cmd, params_.warm_start && stream_flow_);
  stream_flow_ = true;
  cmd.mark("flow");
  return true;
}

void TvL1Flow::record_solve(CommandList& cmd, bool warm) {
  // the pyramids (images, gradients) written, read by the solver
  cmd.barrier(Hazard::ComputeToCompute);
  const int last = levels() - 1;
  int warp_index = 0;
  for (int s = last; s >= 0; --s) {
    Level& l = level_[size_t(s)];
    const LevelSize size = sizes_[size_t(s)];
    if (s == last) {
      if (!warm) {
        // u and p were read by earlier work (a previous solve), and are overwritten by fills now
        cmd.barrier(Hazard::ComputeToTransfer);
        cmd.fill(l.u, 0);
        cmd.fill(l.p, 0);
        // u and p zeroed by fills, read and written by the solver
        cmd.barrier(Hazard::TransferToCompute);
      }
    } else {
      const Level& c = level_[size_t(s + 1)];
      const LevelSize cs = sizes_[size_t(s + 1)];
      const float gain = static_cast<float>(1.0 / params_.zoom);
      if (params_.warm_dual) {
        tvl1_.upsample_state(cmd, c.u, c.p, cs.width, cs.height, l.u, l.p, size.width, size.height, gain);
      } else {
        tvl1_.upsample(cmd, c.u, cs.width, cs.height, l.u, size.width, size.height, gain);
        // p was read by earlier work (a previous solve), and is overwritten by a fill now
        cmd.barrier(Hazard::ComputeToTransfer);
        cmd.fill(l.p, 0);
        // p zeroed by a fill, read and written by the solver
        cmd.barrier(Hazard::TransferToCompute);
      }
      // u (and p) of this level written by the upsampling, read by the warp and the iterations
      cmd.barrier(Hazard::ComputeToCompute);
    }
    for (int k = 0; k < params_.warps_at(s); ++k) record_warp(cmd, s, warp_index++, dual_read_after(s, k));
  }
  tvl1_.unpack(cmd, level_[0].u, out_u_, out_v_, width() * height());
}

// The p that warp k of level s leaves is read by the level's next warp, by the finer level's start
// (warm_dual), or at the coarsest level by the next frame's warm start; otherwise (the finest level's
// last warp in every preset) the warp's last dual step is dead and is not recorded.
bool TvL1Flow::dual_read_after(int s, int k) const {
  return k + 1 < params_.warps_at(s) || (s > 0 && params_.warm_dual) || (s == levels() - 1 && params_.warm_start);
}

void TvL1Flow::record_warp(CommandList& cmd, int s, int warp_index, bool keep_p) {
  Level& l = level_[size_t(s)];
  const int w = sizes_[size_t(s)].width, h = sizes_[size_t(s)].height;
  const Pyramid& p0 = pyramid_[size_t(1 - current_)];
  const Pyramid& p1 = pyramid_[size_t(current_)];
  const bool small = w * h <= TvL1Ops::kSmallLevelPixels;
  if (params_.check_every == 0 && !small) {
    // A fixed schedule: the warp with the first primal step, the remaining steps, the last one with the
    // median (record_fixed_steps). Large levels of even width warp and then take the four-pixel primal step.
    if (TvL1Ops::four_wide(w) && w * h > TvL1Ops::kWarpPrimalLevelPixels) {
      tvl1_.warp_terms(cmd, p0.image[size_t(s)], p1.sampled[size_t(s)], l.u, terms_, w, h);
      // warp terms written, read by the first primal step
      cmd.barrier(Hazard::ComputeToCompute);
      tvl1_.primal(cmd, l.u, l.p, terms_, partials_, w, h, params_.lambda, params_.theta, false);
    } else {
      tvl1_.warp_primal(cmd, p0.image[size_t(s)], p1.sampled[size_t(s)], l.u, l.p, terms_, w, h,
                        params_.lambda, params_.theta);
    }
    // warp terms and u written, read by the next steps
    cmd.barrier(Hazard::ComputeToCompute);
    record_fixed_steps(cmd, s, keep_p);
    return;
  }
  tvl1_.warp_terms(cmd, p0.image[size_t(s)], p1.sampled[size_t(s)], l.u, terms_, w, h);
  // warp terms written, read by the primal steps
  cmd.barrier(Hazard::ComputeToCompute);

  const int n = params_.iterations_at(s), k = params_.check_every;
  const float threshold = static_cast<float>(params_.epsilon * params_.epsilon * double(w) * double(h));
  if (small) {
    const Tvl1SolveSmallPush push{w,
                                  h,
                                  static_cast<float>(params_.lambda * params_.theta),
                                  static_cast<float>(params_.theta),
                                  static_cast<float>(params_.tau / params_.theta),
                                  n,
                                  k,
                                  threshold,
                                  uint32_t(warp_index)};
    tvl1_.solve_small(cmd, l.u, l.p, terms_, counters_, push);
    // u and p written by the solver, read by the median, the next warp or the upsampling
    cmd.barrier(Hazard::ComputeToCompute);
  } else {
    record_iterations(cmd, s, warp_index, keep_p);
  }
  if (params_.median_radius > 0) {
    tvl1_.median(cmd, l.u, median_tmp_, w, h);
    record_copy_into_u(cmd, median_tmp_, s);
  }
}

void TvL1Flow::record_copy_into_u(CommandList& cmd, const Buffer& src, int s) {
  // u's final values written into src (the median, or the swap half of a ping-pong), read by the copy
  // into the level's u; anything else the warp wrote (p) is read after the next barrier (the two chain)
  cmd.barrier(Hazard::ComputeToTransfer);
  cmd.copy(src, level_[size_t(s)].u, 2 * float_bytes(sizes_[size_t(s)].width, sizes_[size_t(s)].height));
  // u written by the copy, read by the next warp or the upsampling
  cmd.barrier(Hazard::TransferToCompute);
}

// The stopping rule's schedule: up to n steps of (primal, dual), gated by indirect dispatches that the
// gate kernel arms every check_every steps.
void TvL1Flow::record_iterations(CommandList& cmd, int s, int warp_index, bool keep_p) {
  Level& l = level_[size_t(s)];
  const int w = sizes_[size_t(s)].width, h = sizes_[size_t(s)].height;
  const int n = params_.iterations_at(s), k = params_.check_every;
  const gpu::Groups groups = tvl1_.step_groups(w, h);
  const Indirect indirect{&args_, vk::DeviceSize(s) * 4 * sizeof(uint32_t)};
  Tvl1GatePush gate{.mode = 0, .count = int32_t(groups.x * groups.y * TvL1Ops::partial_slots()),
                    .threshold = static_cast<float>(params_.epsilon * params_.epsilon * double(w) * double(h)),
                    .args_offset = uint32_t(s) * 4, .groups_x = groups.x, .groups_y = groups.y,
                    .counter = uint32_t(warp_index), .steps = 0};
  tvl1_.gate(cmd, partials_, args_, counters_, gate);
  // dispatch arguments armed, read by the indirect dispatches below
  cmd.barrier(Hazard::ComputeToIndirect);
  int last_gate = 0;
  for (int it = 1; it <= n; ++it) {
    const bool check = it % k == 0;
    tvl1_.primal(cmd, l.u, l.p, terms_, partials_, w, h, params_.lambda, params_.theta, check, &indirect);
    // u (and partial sums) written by the primal step, read by the dual step (after the last step of a
    // warp without a dual: by the gate, the median and what follows the warp)
    cmd.barrier(Hazard::ComputeToCompute);
    if (it < n || keep_p) {
      tvl1_.dual(cmd, l.u, l.p, w, h, params_.tau, params_.theta, &indirect);
      // p written by the dual step, read by the next step
      cmd.barrier(Hazard::ComputeToCompute);
    }
    if (check || it == n) {
      gate.mode = check ? 1 : 2;
      gate.steps = uint32_t(it - last_gate);
      last_gate = it;
      tvl1_.gate(cmd, partials_, args_, counters_, gate);
      // dispatch arguments (maybe zeroed) and counters written, read by the next dispatches
      cmd.barrier(Hazard::ComputeToIndirect);
    }
  }
}

// A fixed schedule of n steps after warp_primal() ran the first primal step: n - 1 (dual, primal) pairs,
// then the last dual (when keep_p) and the median (when there is one). On levels of at most
// kFusedLevelPixels the pairs are fused steps ping-ponging between the level's (u, p) and the swap
// buffers, and the last step brings the state back into the level's buffers when it ended in the swap
// ones: n + 1 dispatches in all (warp included) instead of 2n + 2.
void TvL1Flow::record_fixed_steps(CommandList& cmd, int s, bool keep_p) {
  Level& l = level_[size_t(s)];
  const int w = sizes_[size_t(s)].width, h = sizes_[size_t(s)].height;
  const int pairs = params_.iterations_at(s) - 1;
  const double lambda = params_.lambda, theta = params_.theta, tau = params_.tau;
  const int fused = w * h <= TvL1Ops::kFusedLevelPixels ? pairs : 0;
  for (int j = fused; j < pairs; ++j) {
    tvl1_.dual(cmd, l.u, l.p, w, h, tau, theta);
    // p written by the dual step, read by the primal step
    cmd.barrier(Hazard::ComputeToCompute);
    tvl1_.primal(cmd, l.u, l.p, terms_, partials_, w, h, lambda, theta, false);
    // u written by the primal step, read by the next step
    cmd.barrier(Hazard::ComputeToCompute);
  }
  for (int j = 0; j < fused; ++j) {
    const bool out = j % 2 == 0;  // this step writes the swap buffers
    tvl1_.dual_primal(cmd, out ? l.u : swap_u_, out ? l.p : swap_p_, terms_, out ? swap_u_ : l.u,
                      out ? swap_p_ : l.p, w, h, lambda, theta, tau);
    // (u, p) written by this step, read by the next (and the buffers it read are written next)
    cmd.barrier(Hazard::ComputeToCompute);
  }
  const bool swapped = fused % 2 == 1;  // (u, p) are in the swap buffers
  const Buffer& u = swapped ? swap_u_ : l.u;
  const Buffer& p = swapped ? swap_p_ : l.p;
  // The last dual (when keep_p) writes the level's p; the median, the level's u when u is not there
  // (else a scratch buffer, copied back); without a median, u is copied back when it is not there.
  const bool copy_back = params_.median_radius > 0 ? !swapped : swapped;
  if (params_.median_radius > 0) {
    const Buffer& u_med = swapped ? l.u : median_tmp_;
    if (keep_p) tvl1_.dual_median(cmd, u, p, l.p, u_med, w, h, tau, theta);
    else tvl1_.median(cmd, u, u_med, w, h);
  } else if (keep_p) {
    tvl1_.dual(cmd, u, p, w, h, tau, theta, nullptr, &l.p);
  }
  if (copy_back) {
    record_copy_into_u(cmd, params_.median_radius > 0 ? median_tmp_ : swap_u_, s);
  } else {
    // u and p written, read by the next warp or the upsampling
    cmd.barrier(Hazard::ComputeToCompute);
  }
}

std::vector<int> TvL1Flow::iterations() const {
  std::vector<int> out;
  if (params_.check_every == 0) {
    for (int s = levels() - 1; s >= 0; --s)
      for (int k = 0; k < params_.warps_at(s); ++k) out.push_back(params_.iterations_at(s));
    return out;
  }
  std::vector<uint32_t> counts(counters_.bytes() / sizeof(uint32_t));
  gpu::download(ctx_, counters_, std::span<uint32_t>(counts));
  size_t i = 0;
  for (int s = levels() - 1; s >= 0; --s)
    for (int k = 0; k < params_.warps_at(s); ++k) out.push_back(int(counts[i++]));
  return out;
}

// ---------------------------------------------------------------------------------------------------

TvL1Pair::TvL1Pair(gpu::Context& ctx, int width, int height, const TvL1Params& params)
    : ctx_(ctx), ops_(std::make_unique<ImageOps>(ctx, gpu::Build::Deferred)),
      flow_(std::make_unique<TvL1Flow>(ctx, *ops_, width, height, params, gpu::Build::Deferred)) {
  ring_ = std::make_unique<gpu::FrameRing>(ctx, 1, 8, 2 * flow_->max_dispatches() + 16);
  const vk::DeviceSize byte_words = (vk::DeviceSize(width) * vk::DeviceSize(height) + 3) / 4 * 4;
  const vk::DeviceSize fbytes = float_bytes(width, height);
  bytes0_ = Buffer(ctx, byte_words);
  bytes1_ = Buffer(ctx, byte_words);
  in0_ = Buffer(ctx, fbytes);
  in1_ = Buffer(ctx, fbytes);
  if (!ctx.unified_memory()) {
    stage_in_ = Buffer(ctx, 2 * fbytes, gpu::MemoryUse::Upload);
    stage_out_ = Buffer(ctx, 2 * fbytes, gpu::MemoryUse::Readback);
  }
  // The pipelines of what run() records (both inputs' conversions, a float pair has none, and the
  // pair's flow), recorded dry, in one batch.
  gpu::KernelPlan plan;
  gpu::CommandList dry(plan);
  ops_->to_float(dry, PixelFormat::Grey, bytes0_, width, in0_, width, height);
  flow_->record_pair(dry, in0_, in1_);
  std::vector<gpu::Kernel*> kernels = ops_->kernels();
  std::ranges::copy(flow_->kernels(), std::back_inserter(kernels));
  gpu::build_kernels(ctx, kernels, &plan);
}

TvL1Pair::~TvL1Pair() = default;

size_t TvL1Pair::pipelines() const { return gpu::built_count(ops_->kernels()) + flow_->ops().built(); }

namespace {
template <class Img>
void check_sizes(const Img& a, const Img& b, const TvL1Flow& f) {
  if (a.width() != f.width() || a.height() != f.height() || !a.same_size(b))
    throw InputError(fmt::format("TV-L1 pair: images of {}x{} and {}x{}, expected {}x{}", a.width(), a.height(),
                                 b.width(), b.height(), f.width(), f.height()));
}
}  // namespace

TvL1Pair::Result TvL1Pair::run(const ImageU8& i0, const ImageU8& i1) {
  check_sizes(i0, i1, *flow_);
  const int w = flow_->width(), h = flow_->height();
  const int64_t t0 = monotonic_ns();
  const size_t n = i0.size();
  if (stage_in_.valid()) {
    std::memcpy(stage_in_.mapped(), i0.data(), n);
    std::memcpy(static_cast<char*>(stage_in_.mapped()) + bytes0_.bytes(), i1.data(), n);
  } else {
    std::memcpy(bytes0_.mapped(), i0.data(), n);
    std::memcpy(bytes1_.mapped(), i1.data(), n);
  }
  Result r = run_recorded([&](CommandList& cmd) {
    if (stage_in_.valid()) {
      cmd.copy(stage_in_, bytes0_, bytes0_.bytes(), 0, 0);
      cmd.copy(stage_in_, bytes1_, bytes1_.bytes(), bytes0_.bytes(), 0);
      // 8-bit frames written by the copies, read by the conversion
      cmd.barrier(Hazard::TransferToCompute);
    }
    ops_->to_float(cmd, PixelFormat::Grey, bytes0_, w, in0_, w, h);
    ops_->to_float(cmd, PixelFormat::Grey, bytes1_, w, in1_, w, h);
    // float frames written by the conversion, read by the flow
    cmd.barrier(Hazard::ComputeToCompute);
  });
  r.ms = ns_to_ms(monotonic_ns() - t0);
  return r;
}

TvL1Pair::Result TvL1Pair::run(const ImageF& i0, const ImageF& i1) {
  check_sizes(i0, i1, *flow_);
  const int64_t t0 = monotonic_ns();
  if (stage_in_.valid()) {
    std::memcpy(stage_in_.mapped(), i0.data(), i0.bytes());
    std::memcpy(static_cast<char*>(stage_in_.mapped()) + in0_.bytes(), i1.data(), i1.bytes());
  } else {
    std::memcpy(in0_.mapped(), i0.data(), i0.bytes());
    std::memcpy(in1_.mapped(), i1.data(), i1.bytes());
  }
  Result r = run_recorded([&](CommandList& cmd) {
    if (stage_in_.valid()) {
      cmd.copy(stage_in_, in0_, in0_.bytes(), 0, 0);
      cmd.copy(stage_in_, in1_, in1_.bytes(), in0_.bytes(), 0);
      // float frames written by the copies, read by the flow
      cmd.barrier(Hazard::TransferToCompute);
    }
  });
  r.ms = ns_to_ms(monotonic_ns() - t0);
  return r;
}

TvL1Pair::Result TvL1Pair::run_recorded(const std::function<void(CommandList&)>& inputs) {
  auto slot = ring_->begin();
  if (!slot) throw Error(fmt::format("TV-L1: {}", slot.error().what));
  CommandList& cmd = (*slot)->cmd();
  inputs(cmd);
  flow_->record_pair(cmd, in0_, in1_);
  const vk::DeviceSize fbytes = float_bytes(flow_->width(), flow_->height());
  if (stage_out_.valid()) {
    // flow written by the solver, read by the copies to the readback buffer
    cmd.barrier(Hazard::ComputeToTransfer);
    cmd.copy(flow_->u(), stage_out_, fbytes, 0, 0);
    cmd.copy(flow_->v(), stage_out_, fbytes, 0, fbytes);
  }
  if (auto s = ring_->submit(**slot); !s) throw Error(fmt::format("TV-L1: {}", s.error().what));
  // A pair on a CPU device under load may take seconds; a stall is still reported, after a minute.
  if (auto s = ring_->wait(**slot, 60'000'000'000ull); !s) throw Error(fmt::format("TV-L1: {}", s.error().what));
  Result r;
  r.flow = FlowField(flow_->width(), flow_->height());
  const char* u = stage_out_.valid() ? static_cast<const char*>(stage_out_.mapped())
                                     : static_cast<const char*>(flow_->u().mapped());
  const char* v = stage_out_.valid() ? u + fbytes : static_cast<const char*>(flow_->v().mapped());
  std::memcpy(r.flow.u.data(), u, fbytes);
  std::memcpy(r.flow.v.data(), v, fbytes);
  r.stages = (*slot)->timings();
  return r;
}

}  // namespace mrnav::vision
