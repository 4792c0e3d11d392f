#version 450
#extension GL_GOOGLE_include_directive : require
#include "tvl1_sample.glsl"
// TV-L1 per-warp terms (IPOL tvl1flow_lib.c, start of each warp): warp I1 and its gradient by the current
// flow u (bicubic, specialization constant 3 = 1, or bilinear; the taps computed once for the three) and
// store terms = (I1x(x + u), I1y(x + u), I1(x + u) - I1x(x + u) u1 - I1y(x + u) u2 - I0(x), 0) in the
// packed layout of tvl1_primal.comp (u = (u1, u2)).
// With border masking (constant 4 = 1), pixels whose x + u lies outside [0, w-1] x [0, h-1] get all terms
// 0: no data term there (the IPOL reference zeroes the warped images outside the domain).
// I1 comes packed with its gradient, i1 = (I1, I1x, I1y, 0) per pixel (tvl1_gradient.comp): one load
// per tap for the three. All bindings are texel buffers (imageBuffer, see gpu/kernel.hpp).
// CPU reference: vision::ref::tvl1_warp_terms (double).
layout(local_size_x_id = 0, local_size_y_id = 1, local_size_z_id = 2) in;
layout(constant_id = 3) const bool kBicubic = true;
layout(constant_id = 4) const bool kBorderMask = true;

layout(set = 0, binding = 0, r32f) uniform readonly restrict imageBuffer i0;
layout(set = 0, binding = 1, rgba32f) uniform readonly restrict imageBuffer i1;
layout(set = 0, binding = 2, rg32f) uniform readonly restrict imageBuffer u;
layout(set = 0, binding = 3, rgba32f) uniform writeonly restrict imageBuffer terms;
layout(push_constant) uniform Push {
  int width;
  int height;
} pc;

void main() {
  const ivec2 q = ivec2(gl_GlobalInvocationID.xy);
  const int w = pc.width, h = pc.height;
  if (q.x >= w || q.y >= h) return;
  const int i = q.y * w + q.x;
  const vec2 f = imageLoad(u, i).xy;
  const float x = float(q.x) + f.x, y = float(q.y) + f.y;
  // One store for both outcomes: on lavapipe every store site costs a per-lane loop, taken or not.
  vec4 out_terms = vec4(0.0);
  if (!kBorderMask || (x >= 0.0 && x <= float(w - 1) && y >= 0.0 && y <= float(h - 1))) {
    const Taps t = sample_taps(kBicubic, x, y, w, h, w);
    const vec3 s = TVL1_SAMPLE_V(kBicubic, i1, t).xyz;  // (I1, I1x, I1y) at x + u
    out_terms = vec4(s.y, s.z, s.x - s.y * f.x - s.z * f.y - imageLoad(i0, i).x, 0.0);
  }
  imageStore(terms, i, out_terms);
}
