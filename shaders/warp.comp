#version 450
#extension GL_GOOGLE_include_directive : require
#include "image.glsl"
// Backward warp of an image by a flow field: dst(x) = src(x + u(x)), bicubic (specialization constant 3
// = 1) or bilinear, taps clamped to the image (IPOL's bicubic_interpolation_warp).
// CPU reference: vision::ref::warp (double).
layout(local_size_x_id = 0, local_size_y_id = 1, local_size_z_id = 2) in;
layout(constant_id = 3) const bool kBicubic = true;

// Texel buffers (gpu/kernel.hpp).
layout(set = 0, binding = 0, r32f) uniform readonly restrict imageBuffer src;
layout(set = 0, binding = 1, r32f) uniform readonly restrict imageBuffer u;
layout(set = 0, binding = 2, r32f) uniform readonly restrict imageBuffer v;
layout(set = 0, binding = 3, r32f) uniform writeonly restrict imageBuffer dst;
layout(push_constant) uniform Push {
  int width;
  int height;
} pc;

MRNAV_DEFINE_SAMPLERS(img, src)

void main() {
  const ivec2 p = ivec2(gl_GlobalInvocationID.xy);
  if (p.x >= pc.width || p.y >= pc.height) return;
  const int i = p.y * pc.width + p.x;
  const float x = float(p.x) + imageLoad(u, i).x, y = float(p.y) + imageLoad(v, i).x;
  imageStore(dst, i, vec4(kBicubic ? img_bicubic(x, y, pc.width, pc.height) : img_bilinear(x, y, pc.width, pc.height)));
}
