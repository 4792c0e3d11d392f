// The per-warp data terms at one pixel (IPOL tvl1flow_lib.c, start of each warp), shared by
// tvl1_warp.comp and tvl1_warp_primal.comp: I1 and its gradient sampled at x + u (bicubic or bilinear,
// the taps computed once for the three), terms = (I1x(x + u), I1y(x + u), I1(x + u) - I1x(x + u) u1 -
// I1y(x + u) u2 - I0(x), 0); with border masking, all 0 where x + u leaves [0, w-1] x [0, h-1] (no data
// term there: the IPOL reference zeroes the warped images outside the domain).
// Needs, declared before the include: the texel buffers i0 (r32f, I0) and i1 (rgba32f, (I1, I1x, I1y, 0)
// per pixel, tvl1_gradient.comp) and the constants kBicubic and kBorderMask.
// CPU reference: vision::ref::tvl1_warp_terms (double).
#ifndef MRNAV_TVL1_WARP_GLSL
#define MRNAV_TVL1_WARP_GLSL
#include "tvl1_sample.glsl"

vec4 tvl1_warp_terms(ivec2 q, int i, vec2 f, int w, int h) {
  const float x = float(q.x) + f.x, y = float(q.y) + f.y;
  // One result for both outcomes: on lavapipe every store site costs a per-lane loop, taken or not.
  vec4 out_terms = vec4(0.0);
  if (!kBorderMask || (x >= 0.0 && x <= float(w - 1) && y >= 0.0 && y <= float(h - 1))) {
    const Taps t = sample_taps(kBicubic, x, y, w, h, w);
    const vec3 s = TVL1_SAMPLE_V(kBicubic, i1, t).xyz;  // (I1, I1x, I1y) at x + u
    out_terms = vec4(s.y, s.z, s.x - s.y * f.x - s.z * f.y - imageLoad(i0, i).x, 0.0);
  }
  return out_terms;
}

#endif
