#version 450
#extension GL_GOOGLE_include_directive : require
// Central-difference image gradient, the IPOL reference's centered_gradient: interior
// (I[x+1] - I[x-1]) / 2, one-sided half differences on the border rows and columns, 0 on a 1-wide axis.
// CPU reference: vision::ref::gradient.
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
  const int xl = max(p.x - 1, 0), xr = min(p.x + 1, w - 1);
  const int yu = max(p.y - 1, 0), yd = min(p.y + 1, h - 1);
  imageStore(gx, i, vec4(0.5 * (imageLoad(src, p.y * w + xr).x - imageLoad(src, p.y * w + xl).x)));
  imageStore(gy, i, vec4(0.5 * (imageLoad(src, yd * w + p.x).x - imageLoad(src, yu * w + p.x).x)));
}
