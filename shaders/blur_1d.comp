#version 450
#extension GL_GOOGLE_include_directive : require
#include "image.glsl"
// One pass of a separable symmetric filter (Gaussian smoothing): dst = sum_k w[|k|] src(c + k e_axis),
// k in [-radius, radius], reflect-101 boundary (axis: specialization constant 3, 0 = x, 1 = y). The
// reflection is one comparison per tap whenever the radius is below the image side (no per-tap integer
// modulo, a scalar division per lane on a CPU device); tiny images take the general reflection.
// With constant 4 (kAffine) the pass also applies the joint normalisation of tvl1_minmax.comp,
// dst = (sum - lo) * gain with range = {lo, gain} (the taps sum to 1, so this equals blurring the
// normalised image); without it the range binding is not read.
// With constant 5 (kDecimate) the pass keeps every other sample along its axis: c = 2 * (output
// coordinate), the output being ceil(n / 2) long on that axis. For a zoom factor of 1/2 a pyramid step
// (blur, then bicubic sampling at 2x, 2y: integer positions, where bicubic returns the sample itself)
// is then two decimating passes, a third of the work of full-size passes and a resampling.
// Each invocation writes kOut consecutive outputs along the axis. With a radius of at most kWindow (the
// TV-L1 presmoothing's 4 and every 1/2 zoom's 5) it loads their source samples once into registers and
// weights them there (taps past the radius weigh 0, adding exact zeros): each sample is loaded once for
// all the outputs that use it, where on a CPU device every load is a per-lane gather (`mrnav bench flow`
// times the passes as part of the flow).
// CPU reference: vision::ref::blur_1d (double), after vision::ref::tvl1_normalize when kAffine; for
// kDecimate on both axes, vision::ref::zoom_out(img, 0.5).
layout(local_size_x_id = 0, local_size_y_id = 1, local_size_z_id = 2) in;
layout(constant_id = 3) const int kAxis = 0;
layout(constant_id = 4) const bool kAffine = false;
layout(constant_id = 5) const bool kDecimate = false;

layout(set = 0, binding = 0, r32f) uniform readonly restrict imageBuffer src;  // texel buffers (gpu/kernel.hpp)
layout(set = 0, binding = 1, r32f) uniform writeonly restrict imageBuffer dst;
// The taps and the range are texel buffers too: on lavapipe an indexed storage-buffer load costs a
// per-lane loop even when the index is uniform.
layout(set = 0, binding = 2, r32f) uniform readonly restrict imageBuffer taps;   // w[0 .. radius]
layout(set = 0, binding = 3, r32f) uniform readonly restrict imageBuffer range;  // {lo, gain}
layout(push_constant) uniform Push {
  int width;   // source
  int height;
  int radius;
} pc;

const int kOut = 4;     // outputs per invocation (ImageOps::kBlurOutputs)
const int kWindow = 5;  // the largest radius of the register path
const int kStride = kDecimate ? 2 : 1;
const int kSpan = (kOut - 1) * kStride + 1 + 2 * kWindow;  // source samples of the register path

float S(int i) { return imageLoad(src, i).x; }
float W(int k) { return imageLoad(taps, k).x; }

void main() {
  const ivec2 g = ivec2(gl_GlobalInvocationID.xy);
  // Output size: the source's, halved (rounded up) along the axis when decimating.
  const int ow = kDecimate && kAxis == 0 ? (pc.width + 1) / 2 : pc.width;
  const int oh = kDecimate && kAxis == 1 ? (pc.height + 1) / 2 : pc.height;
  const int n = kAxis == 0 ? pc.width : pc.height;        // source length along the axis
  const int on = kAxis == 0 ? ow : oh;                     // output length along it
  const int o0 = (kAxis == 0 ? g.x : g.y) * kOut;          // first output along the axis
  const int across = kAxis == 0 ? g.y : g.x;               // row (x pass) or column (y pass)
  if (o0 >= on || across >= (kAxis == 0 ? oh : ow)) return;
  const int base = kAxis == 0 ? across * pc.width : across;
  const int step = kAxis == 0 ? 1 : ow;  // the source row length is the output's (x is not decimated)
  const int out_base = kAxis == 0 ? across * ow : across;
  const int out_step = kAxis == 0 ? 1 : ow;
  const float lo = kAffine ? imageLoad(range, 0).x : 0.0;
  const float gain = kAffine ? imageLoad(range, 1).x : 1.0;
  const int c0 = o0 * kStride;  // source coordinate of the first output

  if (pc.radius <= kWindow && kWindow < n) {  // uniform
    // Samples c0 - kWindow .. c0 + (kOut - 1) kStride + kWindow, reflected (at most once: kWindow < n);
    // those past the last output's window are loaded but weigh nothing.
    float v[kSpan];
    for (int j = 0; j < kSpan; ++j) {
      const int i = abs(c0 - kWindow + j);
      v[j] = S(base + clamp(i < n ? i : 2 * n - 2 - i, 0, n - 1) * step);  // clamp: unused tail
    }
    float w[kWindow + 1];
    for (int k = 0; k <= kWindow; ++k) w[k] = k <= pc.radius ? W(k) : 0.0;
    for (int o = 0; o < kOut; ++o) {
      const int m = kWindow + o * kStride;  // the output's centre in v
      float sum = w[0] * v[m];
      for (int k = 1; k <= kWindow; ++k) sum += w[k] * (v[m - k] + v[m + k]);
      if (kAffine) sum = (sum - lo) * gain;
      if (o0 + o < on) imageStore(dst, out_base + (o0 + o) * out_step, vec4(sum));
    }
    return;
  }
  for (int o = 0; o < kOut && o0 + o < on; ++o) {
    const int c = c0 + o * kStride;
    float sum = W(0) * S(base + c * step);
    if (pc.radius < n) {  // uniform: one reflection at most on either side
      for (int k = 1; k <= pc.radius; ++k) {
        const int l = abs(c - k);
        const int r = c + k < n ? c + k : 2 * n - 2 - (c + k);
        sum += W(k) * (S(base + l * step) + S(base + r * step));
      }
    } else {
      for (int k = 1; k <= pc.radius; ++k)
        sum += W(k) * (S(base + reflect101(c - k, n) * step) + S(base + reflect101(c + k, n) * step));
    }
    if (kAffine) sum = (sum - lo) * gain;
    imageStore(dst, out_base + (c / kStride) * out_step, vec4(sum));
  }
}
