#version 450
#extension GL_GOOGLE_include_directive : require
// TV-L1 per-warp terms: the warp of I1 and its gradient by the current flow u (bicubic, specialization
// constant 3 = 1, or bilinear) into terms = (I1wx, I1wy, rho_c, 0), the packed layout of
// tvl1_primal.comp (u = (u1, u2)); with border masking (constant 4 = 1) no data term where x + u leaves
// the image. Body: common/tvl1_warp.glsl. I1 comes packed with its gradient, i1 = (I1, I1x, I1y, 0) per
// pixel (tvl1_gradient.comp): one load per tap for the three. All bindings are texel buffers
// (imageBuffer, see gpu/kernel.hpp).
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

#include "tvl1_warp.glsl"

void main() {
  const ivec2 q = ivec2(gl_GlobalInvocationID.xy);
  const int w = pc.width, h = pc.height;
  if (q.x >= w || q.y >= h) return;
  const int i = q.y * w + q.x;
  imageStore(terms, i, tvl1_warp_terms(q, i, imageLoad(u, i).xy, w, h));
}
