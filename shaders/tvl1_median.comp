#version 450
#extension GL_GOOGLE_include_directive : require
// Median filter of the flow, each component over a (2r+1) x (2r+1) window (r = specialization constant
// 3, 1 or 2), taps clamped to the image, as OpenCV's TV-L1 applies between warps. Both components go
// through one selection network at once (vec2 min/max are per component). Packed u = (u1, u2).
// Body: common/tvl1_median.glsl. CPU reference: vision::ref::median.
layout(local_size_x_id = 0, local_size_y_id = 1, local_size_z_id = 2) in;
layout(constant_id = 3) const int kRadius = 1;

layout(set = 0, binding = 0, rg32f) uniform readonly restrict imageBuffer src;  // texel buffers (gpu/kernel.hpp)
layout(set = 0, binding = 1, rg32f) uniform writeonly restrict imageBuffer dst;
layout(push_constant) uniform Push {
  int width;
  int height;
} pc;

#define TVL1_MEDIAN_SRC src
#include "tvl1_median.glsl"

void main() {
  const ivec2 q = ivec2(gl_GlobalInvocationID.xy);
  if (q.x >= pc.width || q.y >= pc.height) return;
  imageStore(dst, q.y * pc.width + q.x, vec4(tvl1_median_at(q, pc.width, pc.height), 0.0, 0.0));
}
