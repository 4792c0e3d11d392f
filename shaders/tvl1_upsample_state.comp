#version 450
#extension GL_GOOGLE_include_directive : require
#include "tvl1_sample.glsl"
// The solver state up one pyramid level in one dispatch, when the dual variable is carried up
// (warm_dual): the flow u = (u1, u2) as tvl1_upsample_flow.comp (bicubic, specialization constant 3 = 1,
// or bilinear; times gain = 1/zoom; the same values) and the dual p = (p11, p12, p21, p22) bilinear,
// gain 1 (a convex combination: |p| <= 1 stays true). Conventions of common/tvl1_upsample.glsl. Texel buffers (imageBuffer, see gpu/kernel.hpp).
// CPU reference: vision::ref::resample per channel (double).
layout(local_size_x_id = 0, local_size_y_id = 1, local_size_z_id = 2) in;
layout(constant_id = 3) const bool kBicubic = true;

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

void main() {
  const ivec2 q = ivec2(gl_GlobalInvocationID.xy);
  if (q.x >= pc.dst_width || q.y >= pc.dst_height) return;
  const float x = float(q.x) * pc.scale_x, y = float(q.y) * pc.scale_y;
  const int i = q.y * pc.dst_width + q.x;
  const Taps tu = sample_taps(kBicubic, x, y, pc.src_width, pc.src_height, pc.src_width);
  imageStore(dst_u, i, pc.gain * TVL1_SAMPLE_V(kBicubic, src_u, tu));
  const Taps tp = sample_taps(false, x, y, pc.src_width, pc.src_height, pc.src_width);
  imageStore(dst_p, i, TVL1_SAMPLE_V(false, src_p, tp));
}
