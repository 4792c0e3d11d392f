#version 450
#extension GL_GOOGLE_include_directive : require
#include "image.glsl"
// One pass of the TV-L1 pyramid's separable Gaussian: dst = sum_k w[|k|] src(c + k e_axis), k in
// [-radius, radius], reflect-101 boundary (axis: specialization constant 3, 0 = x, 1 = y), the same
// result as blur_1d.comp without its per-tap integer modulo (a scalar division per lane on a CPU device)
// whenever the radius is below the image side; tiny levels take the general reflection.
// With constant 4 (kAffine) the pass also applies the joint normalisation of tvl1_minmax.comp,
// dst = (sum - lo) * gain with range = {lo, gain} (the taps sum to 1, so this equals blurring the
// normalised image).
// With constant 5 (kDecimate) the pass keeps every other sample along its axis: c = 2 * (output
// coordinate), the output being ceil(n / 2) long on that axis. For a zoom factor of 1/2 the pyramid step
// (blur, then bicubic sampling at 2x, 2y: integer positions, where bicubic returns the sample itself)
// is then two decimating passes, a third of the work of full-size passes and a resampling.
// CPU reference: vision::ref::blur_1d (double), after vision::ref::tvl1_normalize when kAffine; for
// kDecimate on both axes, vision::ref::zoom_out(img, 0.5).
layout(local_size_x_id = 0, local_size_y_id = 1, local_size_z_id = 2) in;
layout(constant_id = 3) const int kAxis = 0;
layout(constant_id = 4) const bool kAffine = false;
layout(constant_id = 5) const bool kDecimate = false;

layout(set = 0, binding = 0, r32f) uniform readonly restrict imageBuffer src;  // texel buffers (gpu/kernel.hpp)
layout(set = 0, binding = 1, r32f) uniform writeonly restrict imageBuffer dst;
// The taps and the range are texel buffers too: on lavapipe an indexed storage-buffer load costs a
// per-lane loop even when the index is uniform (with them this pass took twice as long).
layout(set = 0, binding = 2, r32f) uniform readonly restrict imageBuffer taps;   // w[0 .. radius]
layout(set = 0, binding = 3, r32f) uniform readonly restrict imageBuffer range;  // {lo, gain}
layout(push_constant) uniform Push {
  int width;   // source
  int height;
  int radius;
} pc;

float S(int i) { return imageLoad(src, i).x; }
float W(int k) { return imageLoad(taps, k).x; }

void main() {
  const ivec2 p = ivec2(gl_GlobalInvocationID.xy);
  // Output size: the source's, halved (rounded up) along the axis when decimating.
  const int ow = kDecimate && kAxis == 0 ? (pc.width + 1) / 2 : pc.width;
  const int oh = kDecimate && kAxis == 1 ? (pc.height + 1) / 2 : pc.height;
  if (p.x >= ow || p.y >= oh) return;
  const int n = kAxis == 0 ? pc.width : pc.height;
  const int c = (kAxis == 0 ? p.x : p.y) * (kDecimate ? 2 : 1);
  const int base = kAxis == 0 ? p.y * pc.width : p.x;
  const int step = kAxis == 0 ? 1 : ow;  // the source row length is the output's (x is not decimated)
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
  if (kAffine) sum = (sum - imageLoad(range, 0).x) * imageLoad(range, 1).x;
  imageStore(dst, p.y * ow + p.x, vec4(sum));
}
