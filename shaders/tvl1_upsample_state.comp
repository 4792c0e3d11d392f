#version 450
#extension GL_GOOGLE_include_directive : require
#include "tvl1_sample.glsl"
// The solver state up one pyramid level in one dispatch, when the dual variable is carried up
// (warm_dual): the flow u = (u1, u2) as tvl1_upsample_flow.comp (bicubic, specialization constant 3 = 1,
// or bilinear; times gain = 1/zoom; the same values) and the dual p = (p11, p12, p21, p22) bilinear,
// gain 1 (a convex combination: |p| <= 1 stays true). Conventions of common/tvl1_upsample.glsl. Texel buffers (imageBuffer, see gpu/kernel.hpp).
// With specialization constant 4 (kHalf: the destination exactly twice the source in both axes, scale
// 1/2) each invocation writes a 2x2 block of the destination: its four sample positions (X, X + 1/2) x
// (Y, Y + 1/2) share one clamped 4x4 (bicubic) or 2x2 (bilinear) window of source texels, loaded once
// (16 + 4 loads for 4 pixels instead of 64 + 16; on lavapipe every load is a gather of its own); each
// pixel's weights and sums are those of the one-pixel path, term for term.
// CPU reference: vision::ref::resample per channel (double).
layout(local_size_x_id = 0, local_size_y_id = 1, local_size_z_id = 2) in;
layout(constant_id = 3) const bool kBicubic = true;
layout(constant_id = 4) const bool kHalf = false;

layout(set = 0, binding = 0, rg32f) uniform readonly restrict imageBuffer src_u;
layout(set = 0, binding = 1, rgba32f) uniform readonly restrict imageBuffer src_p;
layout(set = 0, binding = 2, rg32f) uniform writeonly restrict imageBuffer dst_u;
layout(set = 0, binding = 3, rgba32f) uniform writeonly restrict imageBuffer dst_p;
layout(push_constant) uniform Push {
  int src_width;
  int src_height;
  int dst_width;
  int dst_height;
  float scale_x;
  float scale_y;
  float gain;  // of u
} pc;

// TVL1_BICUBIC_V and TVL1_BILINEAR_V of tvl1_sample.glsl on a window already loaded (win[row][col]).
vec4 row4(const vec4 r[4], const vec4 wx) { return wx.x * r[0] + wx.y * r[1] + wx.z * r[2] + wx.w * r[3]; }
vec4 bicubic(const vec4 win[4][4], const Taps t) {
  return t.wy.x * row4(win[0], t.wx) + t.wy.y * row4(win[1], t.wx) + t.wy.z * row4(win[2], t.wx) +
         t.wy.w * row4(win[3], t.wx);
}
vec4 bilinear(const vec4 win[2][2], const Taps t) {
  return mix(mix(win[0][0], win[0][1], t.wx.y), mix(win[1][0], win[1][1], t.wx.y), t.wy.y);
}

void main() {
  const ivec2 q = ivec2(gl_GlobalInvocationID.xy);
  if (!kHalf) {
    if (q.x >= pc.dst_width || q.y >= pc.dst_height) return;
    const float x = float(q.x) * pc.scale_x, y = float(q.y) * pc.scale_y;
    const int i = q.y * pc.dst_width + q.x;
    const Taps tu = sample_taps(kBicubic, x, y, pc.src_width, pc.src_height, pc.src_width);
    imageStore(dst_u, i, pc.gain * TVL1_SAMPLE_V(kBicubic, src_u, tu));
    const Taps tp = sample_taps(false, x, y, pc.src_width, pc.src_height, pc.src_width);
    imageStore(dst_p, i, TVL1_SAMPLE_V(false, src_p, tp));
    return;
  }
  if (q.x >= pc.src_width || q.y >= pc.src_height) return;
  // The block's sample positions: x = X or X + 1/2 (the same floor X), y likewise.
  Taps tu[4], tp[4];
  for (int k = 0; k < 4; ++k) {
    const float x = float(2 * q.x + (k & 1)) * 0.5, y = float(2 * q.y + (k >> 1)) * 0.5;
    tu[k] = sample_taps(kBicubic, x, y, pc.src_width, pc.src_height, pc.src_width);
    tp[k] = sample_taps(false, x, y, pc.src_width, pc.src_height, pc.src_width);
  }
  vec4 u[4];
  if (kBicubic) {
    vec4 win[4][4];
    for (int r = 0; r < 4; ++r)
      for (int c = 0; c < 4; ++c) win[r][c] = imageLoad(src_u, tu[0].row[r] + tu[0].col[c]);
    for (int k = 0; k < 4; ++k) u[k] = bicubic(win, tu[k]);
  } else {
    vec4 win[2][2];
    for (int r = 0; r < 2; ++r)
      for (int c = 0; c < 2; ++c) win[r][c] = imageLoad(src_u, tu[0].row[r] + tu[0].col[c]);
    for (int k = 0; k < 4; ++k) u[k] = bilinear(win, tu[k]);
  }
  vec4 pw[2][2];
  for (int r = 0; r < 2; ++r)
    for (int c = 0; c < 2; ++c) pw[r][c] = imageLoad(src_p, tp[0].row[r] + tp[0].col[c]);
  for (int k = 0; k < 4; ++k) {
    const int i = (2 * q.y + (k >> 1)) * pc.dst_width + 2 * q.x + (k & 1);
    imageStore(dst_u, i, pc.gain * u[k]);
    imageStore(dst_p, i, bilinear(pw, tp[k]));
  }
}
