#version 450
#extension GL_GOOGLE_include_directive : require
// Compact output 1: a low-resolution metric depth map from the fused inverse depth. Each output cell
// covers factor x factor pixels; the confident ones (count >= min_count, rho > rho_min,
// sqrt(var) <= rel_sigma * rho) are combined by inverse-variance weighting of rho, and the cell's depth
// is 1 / rho (metres when the translation scale is metric), or 0 with fewer than min_valid of them.
// CPU reference: ego::ref::lowres_depth.
// Per-pixel arrays are texel buffers (imageBuffer, gpu/kernel.hpp).
layout(local_size_x_id = 0, local_size_y_id = 1, local_size_z_id = 2) in;

layout(set = 0, binding = 0, rgba32f) uniform readonly restrict imageBuffer state;
layout(set = 0, binding = 1) writeonly buffer Depth { float depth[]; };
layout(push_constant) uniform Push {
  int width;
  int height;
  int out_width;
  int out_height;
  int factor;
  int min_valid;
  float min_count;
  float rel_sigma;
  float rho_min;
} pc;

void main() {
  const ivec2 c = ivec2(gl_GlobalInvocationID.xy);
  if (c.x >= pc.out_width || c.y >= pc.out_height) return;
  float sw = 0.0, swr = 0.0;
  int valid = 0;
  const int x0 = c.x * pc.factor, y0 = c.y * pc.factor;
  const int x1 = min(x0 + pc.factor, pc.width), y1 = min(y0 + pc.factor, pc.height);
  for (int y = y0; y < y1; ++y)
    for (int x = x0; x < x1; ++x) {
      const vec4 st = imageLoad(state, y * pc.width + x);
      if (st.z < pc.min_count || !(st.x > pc.rho_min) || st.y > pc.rel_sigma * pc.rel_sigma * st.x * st.x) continue;
      const float wt = 1.0 / max(st.y, 1e-20);
      sw += wt;
      swr += wt * st.x;
      ++valid;
    }
  depth[c.y * pc.out_width + c.x] = valid >= pc.min_valid && swr > 0.0 ? sw / swr : 0.0;
}
