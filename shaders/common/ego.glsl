// Shared code of the egomotion and inverse-depth kernels (shaders/ego_*.comp): the camera model, the
// motion-field bases, robust weights, the exact two-view warp and the deterministic reduction.
// Double-precision twins: src/ego/camera_model.cpp and src/ego/ref/ego_ref.cpp.
//
// Conventions (include/mrnav/ego/camera_model.hpp): camera x right, y down, z forward; normalised
// undistorted coordinates n; pixel = f * distort(n) + c (Brown-Conrady k1 k2 p1 p2 k3); motion of frame B
// relative to A as x_A = R x_B + t, passed to the kernels as M = R^T (rows m0.xyz, m1.xyz, m2.xyz) and
// s = R^T t (m0.w, m1.w, m2.w): a pixel n of A with inverse depth rho lands in B at proj(M (n, 1) - rho s).
#ifndef MRNAV_EGO_GLSL
#define MRNAV_EGO_GLSL

// The push-constant block every ego kernel starts with (C++ mirror: ego::MotionPush, 112 bytes).
#define MRNAV_EGO_PUSH_FIELDS \
  vec4 kf;    /* fx fy cx cy */ \
  vec4 kd;    /* k1 k2 p1 p2 */ \
  vec4 m0;    /* rows of R^T, and R^T t in w */ \
  vec4 m1; \
  vec4 m2; \
  float k3; \
  int width; \
  int height; \
  int mode;   /* per kernel */ \
  vec4 p      /* per kernel */

vec2 ego_distort(vec2 n, vec4 kd, float k3) {
  float x = n.x, y = n.y, r2 = x * x + y * y;
  float radial = 1.0 + r2 * (kd.x + r2 * (kd.y + r2 * k3));
  return vec2(x * radial + 2.0 * kd.z * x * y + kd.w * (r2 + 2.0 * x * x),
              y * radial + kd.z * (r2 + 2.0 * y * y) + 2.0 * kd.w * x * y);
}

// Pixel Jacobian d(pixel)/d(n) as rows (j0 = d u / d n, j1 = d v / d n).
void ego_pixel_jacobian(vec2 n, vec4 kf, vec4 kd, float k3, bool distorted, out vec2 j0, out vec2 j1) {
  if (!distorted) {
    j0 = vec2(kf.x, 0.0);
    j1 = vec2(0.0, kf.y);
    return;
  }
  float x = n.x, y = n.y, r2 = x * x + y * y;
  float radial = 1.0 + r2 * (kd.x + r2 * (kd.y + r2 * k3));
  float dr = 2.0 * kd.x + r2 * (4.0 * kd.y + 6.0 * k3 * r2);
  float cross = dr * x * y + 2.0 * kd.z * x + 2.0 * kd.w * y;
  j0 = kf.x * vec2(radial + dr * x * x + 2.0 * kd.z * y + 6.0 * kd.w * x, cross);
  j1 = kf.y * vec2(cross, radial + dr * y * y + 6.0 * kd.z * y + 2.0 * kd.w * x);
}

vec2 ego_pixel(vec2 n, vec4 kf, vec4 kd, float k3, bool distorted) {
  vec2 nd = distorted ? ego_distort(n, kd, k3) : n;
  return kf.xy * nd + kf.zw;
}

// Normalised coordinates of pixel (x, y): from the undistortion map when distorted, else analytic.
// MAP: the normalised-coordinate map of a distorted camera, an rg32f texel buffer.
#define MRNAV_EGO_NORMALIZED(NAME, MAP)                                                   \
  vec2 NAME(int x, int y, int w, vec4 kf, bool distorted) {                               \
    if (distorted) return imageLoad(MAP, y * w + x).xy;                                   \
    return (vec2(float(x), float(y)) - kf.zw) / kf.xy;                                    \
  }

// The motion-field row of pixel n for an image gradient h expressed in normalised units
// (h = J^T grad I): the 6 coefficients of (t, omega) in grad I . W(n) m, with W = J [rho A_n | B_n],
// as ja = (t_x, t_y, t_z, omega_x) and jb = (omega_y, omega_z).
void ego_row(vec2 n, vec2 h, float rho, out vec4 ja, out vec2 jb) {
  float x = n.x, y = n.y;
  ja = vec4(-rho * h.x, -rho * h.y, rho * (h.x * x + h.y * y), h.x * x * y + h.y * (1.0 + y * y));
  jb = vec2(-h.x * (1.0 + x * x) - h.y * x * y, h.x * y - h.y * x);
}

// Robust weights: 0 least squares, 1 Huber (threshold k), 2 Tukey biweight (threshold k).
float ego_weight(float r_abs, int mode, float k) {
  if (mode == 1) return r_abs <= k ? 1.0 : k / r_abs;
  if (mode == 2) {
    float q = r_abs / k;
    return q < 1.0 ? (1.0 - q * q) * (1.0 - q * q) : 0.0;
  }
  return 1.0;
}

// Where pixel n of A with inverse depth rho lands in B: X = M (n, 1) - rho s. False when behind B.
bool ego_transfer(vec2 n, float rho, vec4 m0, vec4 m1, vec4 m2, out vec3 X) {
  vec3 r = vec3(n, 1.0);
  X = vec3(dot(m0.xyz, r), dot(m1.xyz, r), dot(m2.xyz, r)) - rho * vec3(m0.w, m1.w, m2.w);
  return X.z > 1e-6;
}

// The reduction slots (C++: ego::Slot), 48 floats held as 12 vec4 accumulators (named, never indexed,
// so that they stay in registers): 21 upper-triangle Gram entries (row-major), 6 right-hand side entries
// sum w J r, then sum w r^2, sum w, valid count, sum r^2, a texture sum (|grad I|^2), and a 16-bin
// histogram of |r| in half-octaves around a reference scale s0 (bin k: |r| / s0 in
// [2^((k-8)/2), 2^((k-7)/2)), the ends open), from which the CPU takes the median for the robust scale.
#define MRNAV_EGO_ACCUMULATORS vec4 s0, s1, s2, s3, s4, s5, s6, s7, s8, s9, s10, s11
#define MRNAV_EGO_ACCUMULATORS_ZERO \
  s0 = s1 = s2 = s3 = s4 = s5 = s6 = s7 = s8 = s9 = s10 = s11 = vec4(0.0)

// Adds w J^T J (upper triangle) and w J^T r for one row J = (ja, jb) into slots 0..26.
void ego_accumulate(inout vec4 s0, inout vec4 s1, inout vec4 s2, inout vec4 s3, inout vec4 s4, inout vec4 s5,
                    inout vec4 s6, vec4 ja, vec2 jb, float r, float w) {
  const vec4 wa = w * ja;
  const vec2 wb = w * jb;
  s0 += wa.x * ja;                                      // H00 H01 H02 H03
  s1 += vec4(wa.x * jb, wa.y * ja.yz);                  // H04 H05 H11 H12
  s2 += vec4(wa.y * ja.w, wa.y * jb, wa.z * ja.z);      // H13 H14 H15 H22
  s3 += vec4(wa.z * ja.w, wa.z * jb, wa.w * ja.w);      // H23 H24 H25 H33
  s4 += vec4(wa.w * jb, wb.x * jb);                     // H34 H35 H44 H45
  s5 += vec4(wb.y * jb.y, wa.xyz * r);                  // H55 b0 b1 b2
  s6.xyz += vec3(wa.w * r, wb * r);                     // b3 b4 b5
}

void ego_histogram(inout vec4 s8, inout vec4 s9, inout vec4 s10, inout vec4 s11, float r_abs, float s0) {
  const int bin = clamp(int(floor(2.0 * log2(max(r_abs, 1e-30) / s0))) + 8, 0, 15);
  const ivec4 b = ivec4(bin);
  s8 += vec4(equal(b, ivec4(0, 1, 2, 3)));
  s9 += vec4(equal(b, ivec4(4, 5, 6, 7)));
  s10 += vec4(equal(b, ivec4(8, 9, 10, 11)));
  s11 += vec4(equal(b, ivec4(12, 13, 14, 15)));
}

#endif
