#version 450
#extension GL_GOOGLE_include_directive : require
// The TV-L1 pyramid's per-level sample image: dst = (I, Ix, Iy, 0) per pixel, with the gradient of
// gradient.comp (IPOL's centered_gradient: interior (I[x+1] - I[x-1]) / 2, one-sided half differences
// on the border rows and columns, 0 on a 1-wide axis). Packed so that the warp (tvl1_warp.comp) reads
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

float S(int i) { return imageLoad(src, i).x; }

void main() {
  const ivec2 p = ivec2(gl_GlobalInvocationID.xy);
  const int w = pc.width, h = pc.height;
  if (p.x >= w || p.y >= h) return;
  const int i = p.y * w + p.x;
  const int xl = max(p.x - 1, 0), xr = min(p.x + 1, w - 1);
  const int yu = max(p.y - 1, 0), yd = min(p.y + 1, h - 1);
  const float gx = 0.5 * (S(p.y * w + xr) - S(p.y * w + xl));
  const float gy = 0.5 * (S(yd * w + p.x) - S(yu * w + p.x));
  imageStore(dst, i, vec4(S(i), gx, gy, 0.0));
}
