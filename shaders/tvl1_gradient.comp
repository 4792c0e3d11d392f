#version 450
#extension GL_GOOGLE_include_directive : require
#include "image.glsl"
// The TV-L1 pyramid's per-level sample image: dst = (I, Ix, Iy, 0) per pixel, the gradient as
// gradient.comp's (image.glsl's MRNAV_CENTRAL_GRADIENT, IPOL's centered_gradient). Packed so that the warp (tvl1_warp.comp) reads
// each bicubic tap of I1 and its gradient with one load instead of three: on lavapipe a texel load
// costs about the same for one channel as for four.
// CPU reference: the image itself and vision::ref::gradient.
layout(local_size_x_id = 0, local_size_y_id = 1, local_size_z_id = 2) in;

// Texel buffers (gpu/kernel.hpp).
layout(set = 0, binding = 0, r32f) uniform readonly restrict imageBuffer src;
layout(set = 0, binding = 1, rgba32f) uniform writeonly restrict imageBuffer dst;
layout(push_constant) uniform Push {
  int width;
  int height;
} pc;

void main() {
  const ivec2 p = ivec2(gl_GlobalInvocationID.xy);
  const int w = pc.width, h = pc.height;
  if (p.x >= w || p.y >= h) return;
  const int i = p.y * w + p.x;
  imageStore(dst, i, vec4(imageLoad(src, i).x, MRNAV_CENTRAL_GRADIENT(src, p, w, h), 0.0));
}
