#version 450
#extension GL_GOOGLE_include_directive : require
#include "image.glsl"
// Central-difference image gradient (image.glsl's MRNAV_CENTRAL_GRADIENT, IPOL's centered_gradient) as
// two planes. CPU reference: vision::ref::gradient.
layout(local_size_x_id = 0, local_size_y_id = 1, local_size_z_id = 2) in;

// Texel buffers (gpu/kernel.hpp).
layout(set = 0, binding = 0, r32f) uniform readonly restrict imageBuffer src;
layout(set = 0, binding = 1, r32f) uniform writeonly restrict imageBuffer gx;
layout(set = 0, binding = 2, r32f) uniform writeonly restrict imageBuffer gy;
layout(push_constant) uniform Push {
  int width;
  int height;
} pc;

void main() {
  const ivec2 p = ivec2(gl_GlobalInvocationID.xy);
  const int w = pc.width, h = pc.height;
  if (p.x >= w || p.y >= h) return;
  const int i = p.y * w + p.x;
  const vec2 g = MRNAV_CENTRAL_GRADIENT(src, p, w, h);
  imageStore(gx, i, vec4(g.x));
  imageStore(gy, i, vec4(g.y));
}
