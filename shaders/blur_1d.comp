#version 450
#extension GL_GOOGLE_include_directive : require
#include "image.glsl"
// One pass of a separable symmetric filter (Gaussian smoothing): dst = sum_k w[|k|] src(p + k e_axis),
// k in [-radius, radius], reflect-101 boundary. Axis (specialization constant 3): 0 = x, 1 = y.
// CPU reference: vision::ref::blur_1d (double).
layout(local_size_x_id = 0, local_size_y_id = 1, local_size_z_id = 2) in;
layout(constant_id = 3) const int kAxis = 0;

layout(set = 0, binding = 0, r32f) uniform readonly restrict imageBuffer src;  // texel buffers (gpu/kernel.hpp)
layout(set = 0, binding = 1, r32f) uniform writeonly restrict imageBuffer dst;
layout(set = 0, binding = 2, r32f) uniform readonly restrict imageBuffer taps;  // w[0 .. radius]
layout(push_constant) uniform Push {
  int width;
  int height;
  int radius;
} pc;

float S(int i) { return imageLoad(src, i).x; }
float W(int k) { return imageLoad(taps, k).x; }

void main() {
  const ivec2 p = ivec2(gl_GlobalInvocationID.xy);
  if (p.x >= pc.width || p.y >= pc.height) return;
  float sum = W(0) * S(p.y * pc.width + p.x);
  if (kAxis == 0) {
    const int row = p.y * pc.width;
    for (int k = 1; k <= pc.radius; ++k)
      sum += W(k) * (S(row + reflect101(p.x - k, pc.width)) + S(row + reflect101(p.x + k, pc.width)));
  } else {
    for (int k = 1; k <= pc.radius; ++k)
      sum += W(k) * (S(reflect101(p.y - k, pc.height) * pc.width + p.x) +
                        S(reflect101(p.y + k, pc.height) * pc.width + p.x));
  }
  imageStore(dst, p.y * pc.width + p.x, vec4(sum));
}
