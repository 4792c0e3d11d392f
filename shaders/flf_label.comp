#version 450
#extension GL_GOOGLE_include_directive : require
// Fast Line Finder per-pixel stage (Kahn, Kitchen & Riseman 1990, after Burns et al. 1986): Sobel
// gradient (divided by 8: grey levels per pixel; replicated border), magnitude threshold, orientation
// bucket labels over 360 degrees in partition A and, with overlap on, in partition B shifted by half a
// bucket (2N fine bins: A = fine / 2, B = ((fine + 1) mod 2N) / 2), optional bias window on the edge
// orientation. Output per pixel: label word (bits 0-7 A, 8-15 B, 0xFF = none) and (gx, gy).
// CPU reference: match::ref::flf_pixels.
// Per-pixel arrays are texel buffers (imageBuffer, gpu/kernel.hpp).
layout(local_size_x_id = 0, local_size_y_id = 1, local_size_z_id = 2) in;

layout(set = 0, binding = 0, r32f) uniform readonly restrict imageBuffer src;
layout(set = 0, binding = 1, r32ui) uniform writeonly restrict uimageBuffer label;
layout(set = 0, binding = 2, rg32f) uniform writeonly restrict imageBuffer grad;
layout(push_constant) uniform Push {
  int width;
  int height;
  float mag_thresh_sq;
  float offset;
  float inv_fine;
  int n_fine;
  int overlap;
  int n_bias;
  float bias_cos_min;
  float pad0;
  float pad1;
  float pad2;
  vec4 bias_c2;
  vec4 bias_s2;
} pc;

float at(int x, int y) { return imageLoad(src, clamp(y, 0, pc.height - 1) * pc.width + clamp(x, 0, pc.width - 1)).x; }

void main() {
  const ivec2 p = ivec2(gl_GlobalInvocationID.xy);
  if (p.x >= pc.width || p.y >= pc.height) return;
  const int x = p.x, y = p.y;
  const float a00 = at(x - 1, y - 1), a10 = at(x, y - 1), a20 = at(x + 1, y - 1);
  const float a01 = at(x - 1, y), a21 = at(x + 1, y);
  const float a02 = at(x - 1, y + 1), a12 = at(x, y + 1), a22 = at(x + 1, y + 1);
  // Sums of integer grey levels are exact in float; the division by 8 is exact too.
  const float gx = ((a20 + 2.0 * a21 + a22) - (a00 + 2.0 * a01 + a02)) * 0.125;
  const float gy = ((a02 + 2.0 * a12 + a22) - (a00 + 2.0 * a10 + a20)) * 0.125;
  const float m2 = gx * gx + gy * gy;
  const int i = y * pc.width + x;
  imageStore(grad, i, vec4(vec2(gx, gy), 0.0, 0.0));

  uint word = 0xFFFFu;
  bool keep = m2 >= pc.mag_thresh_sq && m2 > 0.0;
  if (keep && pc.n_bias > 0) {
    const float c2 = (gx * gx - gy * gy) / m2, s2 = 2.0 * gx * gy / m2;
    float best = -2.0;
    for (int k = 0; k < pc.n_bias; ++k) best = max(best, c2 * pc.bias_c2[k] + s2 * pc.bias_s2[k]);
    keep = best >= pc.bias_cos_min;
  }
  if (keep) {
    // offset is in [0, 2 pi), so t > -1.5 n_fine: adding 2 n_fine keeps the modulo on non-negatives.
    const float t = (atan(gy, gx) - pc.offset) * pc.inv_fine + float(2 * pc.n_fine);
    const int fine = int(floor(t)) % pc.n_fine;
    const uint a = uint(fine >> 1);
    const uint b = pc.overlap != 0 ? uint(((fine + 1) % pc.n_fine) >> 1) : 0xFFu;
    word = a | (b << 8);
  }
  imageStore(label, i, uvec4(word));
}
