#version 450
#extension GL_GOOGLE_include_directive : require
#include "image.glsl"
#include "ego.glsl"
#include "ego_reduce.glsl"
// Dense egomotion from image gradients (Srinivasan, Roberts, Dellaert, ICVS 2013; docs/algorithms.md A 2.2):
// one Gauss-Newton / IRLS pass at one pyramid level. For every pixel x of frame A with basis inverse
// depth rho(x), the current motion warps x into B exactly (proj(R^T (n, 1) - rho R^T t)), and the
// linearised brightness constancy row
//     g^T W(x) dm = -(I_B(x') - I_A(x)),  g = (grad I_A(x) + grad I_B(x')) / 2   (ESM gradient)
// is weighted (Huber or Tukey on the residual) and summed into the 6x6 normal equations, the right-hand
// side and the residual/weight sums (ego_reduce.glsl). The CPU adds the partials and solves (Eigen).
// Pixels that land outside B are skipped. kEsm = false uses grad I_A alone (one sample of B per pixel
// instead of five). p.z: pixel stride (1: every pixel; 2: every other row and column). CPU reference:
// ego::ref::photometric_sums.
// Per-pixel arrays are texel buffers (imageBuffer, gpu/kernel.hpp).
layout(local_size_x = 64) in;
layout(constant_id = 3) const bool kDistorted = false;
layout(constant_id = 4) const bool kEsm = true;

layout(set = 0, binding = 0, r32f) uniform readonly restrict imageBuffer ia;
layout(set = 0, binding = 1, r32f) uniform readonly restrict imageBuffer ib;
layout(set = 0, binding = 2, r32f) uniform readonly restrict imageBuffer rho;
layout(set = 0, binding = 3, rg32f) uniform readonly restrict imageBuffer nmap;
layout(set = 0, binding = 4) writeonly buffer Partials { vec4 partials[]; };
layout(push_constant) uniform Push {
  MRNAV_EGO_PUSH_FIELDS;  // mode: robust kind; p.x: robust threshold, p.y: histogram scale s0 (grey levels), p.z: stride
} pc;

MRNAV_DEFINE_SAMPLERS(img_b, ib)
MRNAV_EGO_NORMALIZED(normalized_at, nmap)

void main() {
  MRNAV_EGO_ACCUMULATORS;
  MRNAV_EGO_ACCUMULATORS_ZERO;
  const int w = pc.width, h = pc.height;
  const int step = max(int(pc.p.z), 1);
  const int sw = (w + step - 1) / step, sh = (h + step - 1) / step;
  const uint n_samples = uint(sw * sh);
  const uint stride = gl_NumWorkGroups.x * kEgoGroup;
  for (uint j = gl_GlobalInvocationID.x; j < n_samples; j += stride) {
    const int x = int(j % uint(sw)) * step, y = int(j / uint(sw)) * step;
    const uint i = uint(y * w + x);
    const vec2 n = normalized_at(x, y, w, pc.kf, kDistorted);
    const float r_inv = imageLoad(rho, int(i)).x;
    vec3 X;
    if (!ego_transfer(n, r_inv, pc.m0, pc.m1, pc.m2, X)) continue;
    const vec2 q = ego_pixel(X.xy / X.z, pc.kf, pc.kd, pc.k3, kDistorted);
    if (!(q.x >= 0.0 && q.y >= 0.0 && q.x <= float(w - 1) && q.y <= float(h - 1))) continue;
    const float ib_q = img_b_bilinear(q.x, q.y, w, h);
    const int xl = max(x - 1, 0), xr = min(x + 1, w - 1), yu = max(y - 1, 0), yd = min(y + 1, h - 1);
    const vec2 ga = 0.5 * vec2(imageLoad(ia, y * w + xr).x - imageLoad(ia, y * w + xl).x, imageLoad(ia, yd * w + x).x - imageLoad(ia, yu * w + x).x);
    vec2 g = ga;
    if (kEsm) {
      const vec2 gb = 0.5 * vec2(img_b_bilinear(q.x + 1.0, q.y, w, h) - img_b_bilinear(q.x - 1.0, q.y, w, h),
                                 img_b_bilinear(q.x, q.y + 1.0, w, h) - img_b_bilinear(q.x, q.y - 1.0, w, h));
      g = 0.5 * (ga + gb);
    }
    vec2 j0, j1;
    ego_pixel_jacobian(n, pc.kf, pc.kd, pc.k3, kDistorted, j0, j1);
    const vec2 hn = g.x * j0 + g.y * j1;  // J^T g: the gradient in normalised units
    vec4 ja;
    vec2 jb;
    ego_row(n, hn, r_inv, ja, jb);
    const float r = ib_q - imageLoad(ia, int(i)).x;
    const float wt = ego_weight(abs(r), pc.mode, pc.p.x);
    ego_accumulate(s0, s1, s2, s3, s4, s5, s6, ja, jb, r, wt);
    s6.w += wt * r * r;
    s7 += vec4(wt, 1.0, r * r, dot(ga, ga));
    ego_histogram(s8, s9, s10, s11, abs(r), pc.p.y);
  }
  MRNAV_EGO_REDUCE_STORE(partials)
}
