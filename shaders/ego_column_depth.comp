#version 450
#extension GL_GOOGLE_include_directive : require
#include "ego.glsl"
// Compact output 2: the nearest obstacle in every image column, within a height band above the floor.
// For column x, every confident pixel (as in ego_lowres_depth) becomes a 3D point, camera depth Z = 1/rho
// along its ray, then a robot-frame point through the camera mount (p_robot = R_rc p_cam + t_rc); points
// whose height lies in [band_lo, band_hi] compete. The kSupport-th nearest depth Z_k (so that a lone wrong
// pixel cannot make an obstacle) picks the nearest surface; as the k-th smallest of noisy depths is biased
// near, the column reports the inverse-variance weighted mean over that surface (points nearer than
// kCluster Z_k): vec4(1 / mean rho, mean robot x, y, z), or zeros when fewer than kSupport points exist.
// CPU reference: ego::ref::column_depth.
// Per-pixel arrays are texel buffers (imageBuffer, gpu/kernel.hpp).
layout(local_size_x_id = 0, local_size_y_id = 1, local_size_z_id = 2) in;
layout(constant_id = 3) const bool kDistorted = false;
layout(constant_id = 4) const int kSupport = 3;  // at most 8

layout(set = 0, binding = 0, rgba32f) uniform readonly restrict imageBuffer state;
layout(set = 0, binding = 1, rg32f) uniform readonly restrict imageBuffer nmap;
layout(set = 0, binding = 2) writeonly buffer Columns { vec4 columns[]; };
layout(push_constant) uniform Push {
  vec4 kf;
  vec4 r0;  // rows of R_robot_camera, translation in w
  vec4 r1;
  vec4 r2;
  int width;
  int height;
  float min_count;
  float rel_sigma;
  float rho_min;
  float band_lo;
  float band_hi;
} pc;

MRNAV_EGO_NORMALIZED(normalized_at, nmap)

const float kCluster = 1.25;

// The robot-frame point of pixel (x, y) when it is a confident in-band point.
bool in_band(int x, int y, out vec4 st, out vec3 pr) {
  st = imageLoad(state, y * pc.width + x);
  if (st.z < pc.min_count || !(st.x > pc.rho_min) || st.y > pc.rel_sigma * pc.rel_sigma * st.x * st.x) return false;
  const vec3 p_cam = vec3(normalized_at(x, y, pc.width, pc.kf, kDistorted), 1.0) / st.x;
  pr = vec3(dot(pc.r0.xyz, p_cam), dot(pc.r1.xyz, p_cam), dot(pc.r2.xyz, p_cam)) + vec3(pc.r0.w, pc.r1.w, pc.r2.w);
  return pr.z >= pc.band_lo && pr.z <= pc.band_hi;
}

void main() {
  const int x = int(gl_GlobalInvocationID.x);
  if (x >= pc.width) return;
  // The 8 nearest depths, sorted, in two vec4 (no array: it would live in scratch memory on CPU devices).
  vec4 lo = vec4(1e30), hi = vec4(1e30);
  int found = 0;
  vec4 st;
  vec3 pr;
  for (int y = 0; y < pc.height; ++y) {
    if (!in_band(x, y, st, pr)) continue;
    ++found;
    // Insertion by compare-and-swap down the sorted list.
    float z = 1.0 / st.x, m;
    m = min(lo.x, z), z = max(lo.x, z), lo.x = m;
    m = min(lo.y, z), z = max(lo.y, z), lo.y = m;
    m = min(lo.z, z), z = max(lo.z, z), lo.z = m;
    m = min(lo.w, z), z = max(lo.w, z), lo.w = m;
    m = min(hi.x, z), z = max(hi.x, z), hi.x = m;
    m = min(hi.y, z), z = max(hi.y, z), hi.y = m;
    m = min(hi.z, z), z = max(hi.z, z), hi.z = m;
    hi.w = min(hi.w, z);
  }
  if (found < kSupport) {
    columns[x] = vec4(0.0);
    return;
  }
  const float kth = kSupport <= 4 ? lo[kSupport - 1] : hi[kSupport - 5];
  const float limit = kth * kCluster;
  float sw = 0.0, swr = 0.0;
  vec3 swp = vec3(0.0);
  for (int y = 0; y < pc.height; ++y) {
    if (!in_band(x, y, st, pr) || 1.0 / st.x > limit) continue;
    const float wt = 1.0 / max(st.y, 1e-20);
    sw += wt;
    swr += wt * st.x;
    swp += wt * pr;
  }
  columns[x] = vec4(sw / swr, swp / sw);
}
