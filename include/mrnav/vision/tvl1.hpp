#pragma once
// TV-L1 dense optical flow on the GPU (Zach, Pock, Bischof 2007, as the IPOL reference of Sanchez,
// Meinhardt-Llopis and Facciolo 2013 sets it out; docs/algorithms.md A 1.1). The CPU
// twin is vision/tvl1_ref.hpp; tests/vision/test_tvl1*.cpp compare them stage by stage and whole.
//
// Contract (TvL1Flow): created once at setup for one image size and parameter set, on the thread that
// owns the Context (the GPU thread), which alone then calls it; it owns its pipelines and every buffer
// it uses (pyramids of two frames, flow and dual variables per level, scratch), so recording allocates
// nothing and does not throw (on devices without push descriptors, given a FrameRing whose descriptor
// pools hold max_dispatches()). The record_* calls only record into the caller's CommandList (a whole frame
// lives in one command buffer, with no host round trip: the stopping rule runs on the GPU through
// indirect dispatches); the caller submits, to one queue in recording order (each recording begins
// with barriers against the work recorded before it, so the next frame may be recorded while the last
// is in flight). The input buffers must be written before the recording's first dispatch (the caller's
// barrier). The buffers returned by the accessors stay valid for the object's life; their contents are
// those of the last recorded flow once its command buffer has completed.
//
// Stages are marked for the profiler: cmd.mark("pyramid") after the pyramids, cmd.mark("flow") after
// the flow.
#include <array>
#include <functional>
#include <memory>
#include <optional>
#include <vector>

#include "mrnav/core/image.hpp"
#include "mrnav/gpu/frame_ring.hpp"
#include "mrnav/vision/image_ops.hpp"
#include "mrnav/vision/tvl1_params.hpp"

namespace mrnav::vision {

// Push-constant blocks, mirrored from shaders/tvl1_*.comp.
struct Tvl1PrimalPush {
  int32_t width, height;
  float lt, theta;
};
static_assert(sizeof(Tvl1PrimalPush) == 16);
struct Tvl1DualPush {
  int32_t width, height;
  float taut;
};
static_assert(sizeof(Tvl1DualPush) == 12);
struct Tvl1DualPrimalPush {
  int32_t width, height;
  float lt, theta, taut;
};
static_assert(sizeof(Tvl1DualPrimalPush) == 20);
struct Tvl1GatePush {
  int32_t mode, count;
  float threshold;
  uint32_t args_offset, groups_x, groups_y, counter, steps;
};
static_assert(sizeof(Tvl1GatePush) == 32);
struct Tvl1SolveSmallPush {
  int32_t width, height;
  float lt, theta, taut;
  int32_t iterations, check_every;
  float threshold;
  uint32_t counter;
};
static_assert(sizeof(Tvl1SolveSmallPush) == 36);
struct Tvl1CountPush {
  int32_t count;
};
static_assert(sizeof(Tvl1CountPush) == 4);
struct Tvl1TexturePush {
  int32_t width, height;
  float theta, taut, alpha;
};
static_assert(sizeof(Tvl1TexturePush) == 20);
// tvl1_upsample_flow.comp and tvl1_upsample_state.comp have the layout of ImageOps' ResamplePush.

// Where an indirect dispatch reads its group counts (a VkDispatchIndirectCommand in `args` at
// `offset` bytes), for the inner iterations gated by the stopping rule.
struct Indirect {
  const gpu::Buffer* args;
  vk::DeviceSize offset;
};

// The TV-L1 kernels (shaders/tvl1_*.comp), each recording one dispatch into a CommandList with no
// barrier (the caller orders them); their CPU twins are in tvl1_ref.hpp. The solver's buffers are packed
// per pixel: u = (u1, u2) (vec2), p = (p11, p12, p21, p22) and terms = (I1wx, I1wy, rho_c, 0) (vec4).
//
// Contract: built once per Context and variant (interpolation, border mask, median radius) at setup; it
// owns only pipelines, so one instance may record into any number of command lists on its thread.
// Build::Now makes every pipeline of the variant; Build::Deferred declares them, and the owner builds
// those its recording dispatches (TvL1Flow does, by a dry run of its recordings).
class TvL1Ops {
 public:
  TvL1Ops(gpu::Context& ctx, Interp interp, bool border_mask, int median_radius,
          gpu::Build build = gpu::Build::Now);
  // Every kernel of the variant, built or declared.
  std::vector<gpu::Kernel*> kernels();
  // Built pipelines, of one shader or in all.
  size_t built(gpu::ShaderId shader) const;
  size_t built() const;

  // Per-pixel kernels run in workgroups of local_size(); partial_slots() partial sums per workgroup.
  static std::array<uint32_t, 3> local_size();
  static uint32_t partial_slots();
  gpu::Groups groups(int width, int height) const;
  // Levels of even width take the tvl1_*_quad.comp kernels: primal(), dual() and dual_primal() four
  // pixels of a row per invocation, median() a 2x2 block, u read as pixel pairs (one rgba32f texel per
  // two pixels, which needs every row to start on a texel). Odd widths take one pixel per invocation.
  static bool four_wide(int width) { return width % 2 == 0; }
  // The four-pixel steps run in one of kQuadShapes workgroup shapes (all of local_size()'s invocations):
  // the one that pads the level's (width / 4) x height invocations least, the widest among equals. On a
  // CPU device the padding lanes cost nearly as much as real ones: at 160x120 (40 invocations a row)
  // 32x8 groups run 64 a row, 8x32 groups 40.
  static constexpr size_t kQuadShapes = 4;
  static size_t quad_shape(int width, int height);
  // The workgroups of primal(), dual() and dual_primal() (and so of the indirect arguments).
  gpu::Groups step_groups(int width, int height) const;
  // Floats the partials buffer needs for a width x height level (zero it once at setup).
  static vk::DeviceSize partials_count(int width, int height);
  static constexpr uint32_t kRangeGroups = 64;  // partial (min, max) pairs of joint_range's first pass

  // Joint [min, max] of a and b (n floats each) in two dispatches with a barrier between:
  // range_partials (2 * kRangeGroups floats), then range = {lo, gain} for blur()'s normalisation.
  void joint_range(gpu::CommandList& cmd, const gpu::Buffer& a, const gpu::Buffer& b, int n,
                   const gpu::Buffer& range_partials, const gpu::Buffer& range) const;
  // One pass of the presmoothing Gaussian (axis 0 = x, 1 = y) over a width x height source; with `range`,
  // the joint normalisation too. blur_1d.comp, as ImageOps::blur_1d, with the normalisation. (The
  // pyramid's zoom steps are ImageOps::zoom_out.)
  void blur(gpu::CommandList& cmd, int axis, const GaussianTaps& taps, const gpu::Buffer& src, const gpu::Buffer& dst,
            int width, int height, const gpu::Buffer* range = nullptr) const;
  // sampled = (I, Ix, Iy, 0) per pixel of a pyramid level (central differences, as vision::ref::gradient);
  // four pixels per invocation at widths that are multiples of 4.
  void gradient(gpu::CommandList& cmd, const gpu::Buffer& image, const gpu::Buffer& sampled, int width,
                int height) const;
  // i1 packed as gradient() writes it.
  void warp_terms(gpu::CommandList& cmd, const gpu::Buffer& i0, const gpu::Buffer& i1, const gpu::Buffer& u,
                  const gpu::Buffer& terms, int width, int height) const;
  // Fixed schedules: warp_terms() and then the first primal() (no check) of the warp in one dispatch,
  // the same values; lambda, theta as for primal().
  // On levels of even width above kWarpPrimalLevelPixels, warp_terms() and the four-pixel primal() are
  // faster, below it the fused dispatch (the per-dispatch table of `mrnav profile` at 640x480 and
  // 160x120 shows the crossing).
  static constexpr int kWarpPrimalLevelPixels = 131072;
  void warp_primal(gpu::CommandList& cmd, const gpu::Buffer& i0, const gpu::Buffer& i1, const gpu::Buffer& u,
                   const gpu::Buffer& p, const gpu::Buffer& terms, int width, int height, double lambda,
                   double theta) const;
  // check: also write the partial sums of squared change. indirect: group counts from the GPU.
  void primal(gpu::CommandList& cmd, const gpu::Buffer& u, const gpu::Buffer& p, const gpu::Buffer& terms,
              const gpu::Buffer& partials, int width, int height, double lambda, double theta, bool check,
              const Indirect* indirect = nullptr) const;
  // In place on p, or from p into p_out.
  void dual(gpu::CommandList& cmd, const gpu::Buffer& u, const gpu::Buffer& p, int width, int height, double tau,
            double theta, const Indirect* indirect = nullptr, const gpu::Buffer* p_out = nullptr) const;
  // A dual step then the next primal step in one dispatch, from (u_in, p_in) to (u_out, p_out) (four
  // distinct buffers), for schedules without the stopping rule, on levels of at most kFusedLevelPixels:
  // the saved dispatch outweighs the extra loads only on small levels. The kernels here are one-pixel
  // ones against fused ones; with the quad kernels the limit still holds for a whole stream. The
  // video preset's stream rate (`mrnav bench flow`) and the per-dispatch table of `mrnav profile` are
  // the figures to re-check it by.
  static constexpr int kFusedLevelPixels = 40000;
  void dual_primal(gpu::CommandList& cmd, const gpu::Buffer& u_in, const gpu::Buffer& p_in, const gpu::Buffer& terms,
                   const gpu::Buffer& u_out, const gpu::Buffer& p_out, int width, int height, double lambda,
                   double theta, double tau) const;
  void gate(gpu::CommandList& cmd, const gpu::Buffer& partials, const gpu::Buffer& args, const gpu::Buffer& counters,
            const Tvl1GatePush& push) const;
  // Every inner iteration of one warp (stopping rule included) in one single-workgroup dispatch, for
  // levels of at most kSmallLevelPixels pixels, where dispatches cost more than the work (one workgroup
  // stops paying once a level fills more than one core of a CPU device; `mrnav profile` times the
  // coarse levels).
  static constexpr int kSmallLevelPixels = 2048;
  void solve_small(gpu::CommandList& cmd, const gpu::Buffer& u, const gpu::Buffer& p, const gpu::Buffer& terms,
                   const gpu::Buffer& counters, const Tvl1SolveSmallPush& push) const;
  void median(gpu::CommandList& cmd, const gpu::Buffer& src, const gpu::Buffer& dst, int width, int height) const;
  // Fixed schedules with a median: the warp's last dual() (from p into p_out, which may be p) and median()
  // of u into u_med (not u) in one dispatch, the same values; a 2x2 block per invocation at even widths.
  void dual_median(gpu::CommandList& cmd, const gpu::Buffer& u, const gpu::Buffer& p, const gpu::Buffer& p_out,
                   const gpu::Buffer& u_med, int width, int height, double tau, double theta) const;
  // The flow u up one level: the interpolation of the constructor, times gain (1/zoom).
  void upsample(gpu::CommandList& cmd, const gpu::Buffer& src, int src_width, int src_height, const gpu::Buffer& dst,
                int dst_width, int dst_height, float gain) const;
  // u as upsample() and the dual p (bilinear, gain 1: |p| <= 1 stays true) in one dispatch; a 2x2 block
  // per invocation when the destination is exactly twice the source (the same values).
  void upsample_state(gpu::CommandList& cmd, const gpu::Buffer& src_u, const gpu::Buffer& src_p, int src_width,
                      int src_height, const gpu::Buffer& dst_u, const gpu::Buffer& dst_p, int dst_width,
                      int dst_height, float gain) const;
  // The structure-texture decomposition (tvl1_texture.comp, TvL1Params::texture): one projection step
  // of the ROF dual of f from q_in into q_out (two floats per pixel, distinct buffers), and the texture
  // f - alpha (f + theta div q) into out (one float per pixel). CPU twins: ref::tvl1_texture_step and
  // ref::tvl1_texture.
  void texture_step(gpu::CommandList& cmd, const gpu::Buffer& f, const gpu::Buffer& q_in, const gpu::Buffer& q_out,
                    int width, int height, double theta, double tau) const;
  void texture_output(gpu::CommandList& cmd, const gpu::Buffer& f, const gpu::Buffer& q, const gpu::Buffer& out,
                      int width, int height, double theta, double alpha) const;
  // The packed flow (u1, u2) to planar u and v, n pixels (four per invocation when n is a multiple of 4).
  void unpack(gpu::CommandList& cmd, const gpu::Buffer& src, const gpu::Buffer& u, const gpu::Buffer& v, int n) const;

 private:
  template <class Self, class F>
  static void each_kernel(Self& self, F&& f);

  gpu::Kernel primal_quad_[kQuadShapes][2], dual_quad_[kQuadShapes], dual_primal_quad_[kQuadShapes],
      gradient_quad_[kQuadShapes];
  gpu::Kernel primal_[2], dual_, dual_primal_, warp_, warp_primal_, gradient_, gate_, minmax_[2], median_,
      median_quad_, dual_median_, dual_median_quad_, upsample_u_, unpack_, unpack_quad_;
  gpu::Kernel upsample_state_[2];  // [one pixel, 2x2 block at 1/2]
  gpu::Kernel blur_[2][2];  // [axis][plain, affine]
  gpu::Kernel solve_small_;
  gpu::Kernel texture_[2];  // [projection step, output]
  int median_radius_;
};

class TvL1Flow {
 public:
  // Throws InputError when params are out of range or the size is empty. Build::Now makes the pipelines
  // that record_pair and record_frame dispatch for these parameters and this size (found by recording
  // both into a dry CommandList), no others; the ImageOps kernels they use must be built by their owner.
  // Build::Deferred leaves the building to the caller (kernels(), gpu::build_kernels with a plan of
  // its own recording, as TvL1Pair does).
  TvL1Flow(gpu::Context& ctx, const ImageOps& ops, int width, int height, const TvL1Params& params,
           gpu::Build build = gpu::Build::Now);
  TvL1Flow(const TvL1Flow&) = delete;
  TvL1Flow& operator=(const TvL1Flow&) = delete;
  ~TvL1Flow();

  int width() const { return sizes_[0].width; }
  int height() const { return sizes_[0].height; }
  const TvL1Params& params() const { return params_; }
  int levels() const { return static_cast<int>(sizes_.size()); }
  LevelSize level_size(int level) const { return sizes_.at(size_t(level)); }

  // An image pair: pyramids of i0 and i1 (float grey, width*height), jointly normalised when
  // params.normalize, then the flow i0 -> i1 from zero. Ends any stream. With params.texture, both
  // frames are first replaced by their textures (record_texture), which are then normalised.
  void record_pair(gpu::CommandList& cmd, const gpu::Buffer& i0, const gpu::Buffer& i1);

  // A stream: the pyramid of `frame` (float grey 0..255, never normalised: a stream's frames must share
  // one scale), reused as the previous frame's next time; from the second frame on, the flow from the
  // previous frame to this one, warm-started (params.warm_start) from the last flow. Fixed cost per
  // frame when params.check_every == 0. Returns false for a stream's first frame (pyramid only). With
  // params.texture, the pyramid is of the frame's texture.
  bool record_frame(gpu::CommandList& cmd, const gpu::Buffer& frame);
  // The next record_frame starts a new stream.
  void reset_stream() { stream_frames_ = 0; }

  // The TV-L1 kernels (built or declared) and what is built of them.
  std::vector<gpu::Kernel*> kernels() { return tvl1_.kernels(); }
  const TvL1Ops& ops() const { return tvl1_; }

  // The flow of the last recorded flow, full resolution, planar u (x) and v (y) in pixels.
  const gpu::Buffer& u() const { return out_u_; }
  const gpu::Buffer& v() const { return out_v_; }

  // The pyramids of the last recorded flow: previous = I0, current = I1 (in a stream, current is the
  // newest frame). Smoothed images per level, and for current the same packed with its central-difference
  // gradient, (I, Ix, Iy, 0) per pixel (what the warp samples).
  const gpu::Buffer& previous_image(int level) const { return pyramid_[1 - current_].image.at(size_t(level)); }
  const gpu::Buffer& current_image(int level) const { return pyramid_[current_].image.at(size_t(level)); }
  const gpu::Buffer& current_sampled(int level) const { return pyramid_[current_].sampled.at(size_t(level)); }

  // Upper bound of the dispatches one record_pair / record_frame records (to size a FrameRing's
  // descriptor pools on devices without push descriptors).
  uint32_t max_dispatches() const;
  // Inner iterations run per (scale, warp), coarsest scale first, of the last completed flow (read back
  // from the GPU's counters; a setup-path read, not for the frame path).
  std::vector<int> iterations() const;

 private:
  struct Pyramid {
    std::vector<gpu::Buffer> image, sampled;  // sampled: (I, Ix, Iy, 0), written where gradients are needed
  };
  // The solver's state, packed per pixel: u = (u1, u2), p = (p11, p12, p21, p22).
  struct Level {
    gpu::Buffer u, p;
  };
  void record_pyramid(gpu::CommandList& cmd, int slot, const gpu::Buffer& frame, bool normalized, bool gradients);
  // params.texture: the texture of `frame` into texture_[k] (barriers before and after).
  const gpu::Buffer& record_texture(gpu::CommandList& cmd, const gpu::Buffer& frame, int k);
  void record_solve(gpu::CommandList& cmd, bool warm);
  // keep_p: the warp's last dual step is recorded (dual_read_after).
  bool dual_read_after(int level, int warp) const;
  void record_warp(gpu::CommandList& cmd, int level, int warp_index, bool keep_p);
  void record_iterations(gpu::CommandList& cmd, int level, int warp_index, bool keep_p);
  void record_fixed_steps(gpu::CommandList& cmd, int level, bool keep_p);
  // The level's u from src (barriers before and after): the end of a warp whose u ended elsewhere.
  void record_copy_into_u(gpu::CommandList& cmd, const gpu::Buffer& src, int level);

  gpu::Context& ctx_;
  const ImageOps& ops_;
  TvL1Params params_;
  std::vector<LevelSize> sizes_;

  TvL1Ops tvl1_;
  std::optional<GaussianTaps> presmooth_;  // none when presmooth_sigma is 0
  GaussianTaps zoom_taps_;
  GaussianTaps identity_taps_;  // one tap of weight 1: normalisation without presmoothing

  std::array<Pyramid, 2> pyramid_;
  std::vector<Level> level_;
  gpu::Buffer terms_;               // per-warp terms (I1wx, I1wy, rho_c, 0), full size, used at each level's
  gpu::Buffer tmp_a_, tmp_b_;       // blur scratch
  gpu::Buffer median_tmp_;          // median output (packed u)
  gpu::Buffer swap_u_, swap_p_;     // the other half of the ping-pong of fused steps (largest fused level)
  gpu::Buffer out_u_, out_v_;       // the planar full-resolution flow
  gpu::Buffer partials_;            // per-workgroup sums of squared change
  gpu::Buffer args_;                // indirect dispatch arguments, 4 uints per level
  gpu::Buffer counters_;            // iterations per (scale, warp)
  gpu::Buffer range_partials_, range_;  // joint min/max: per-workgroup pairs, then {lo, gain}
  gpu::Buffer texture_[2], texture_q_[2];  // params.texture: the two frames' textures, the ROF dual ping-pong

  int current_ = 1;        // pyramid slot holding I1
  int stream_frames_ = 0;  // frames recorded in the current stream (0: none)
  bool stream_flow_ = false;  // a flow of this stream was recorded (warm start possible)
};

// One-shot pairs for tools and benchmarks: CPU images in, FlowField out. The constructor does all the
// setup (pipelines, buffers, a one-slot FrameRing); run() is what is timed, and blocks until the flow is
// back on the CPU. Contract: one thread, the Context's; not for the frame path (it throws on failure).
class TvL1Pair {
 public:
  TvL1Pair(gpu::Context& ctx, int width, int height, const TvL1Params& params);
  ~TvL1Pair();

  struct Result {
    FlowField flow;
    double ms = 0.0;                      // wall time: upload, record, GPU work, download
    std::vector<gpu::StageTime> stages;   // GPU stage times (empty without timestamps)
  };
  // 8-bit grey (converted to float on the GPU) or float grey images of the constructor's size.
  Result run(const ImageU8& i0, const ImageU8& i1);
  Result run(const ImageF& i0, const ImageF& i1);

  const TvL1Flow& flow() const { return *flow_; }
  // Pipelines built (those run() dispatches: ImageOps' and TV-L1's).
  size_t pipelines() const;

 private:
  Result run_recorded(const std::function<void(gpu::CommandList&)>& inputs);

  gpu::Context& ctx_;
  std::unique_ptr<ImageOps> ops_;
  std::unique_ptr<TvL1Flow> flow_;
  std::unique_ptr<gpu::FrameRing> ring_;
  gpu::Buffer bytes0_, bytes1_, in0_, in1_;   // 8-bit input words, float inputs
  gpu::Buffer stage_in_, stage_out_;          // staging where device memory is not mapped
};

}  // namespace mrnav::vision
