// Median selection networks for the median kernels (tvl1_median*.comp, tvl1_dual_median*.comp): the
// compare-exchanges of Batcher's odd-even merge sort for 16 (32) inputs with the 7 (7) missing inputs
// taken as +infinity, pruned backwards to those the middle output depends on; checked against sorting
// on random inputs. On the variables v[0..n-1]:
//   CX(a, b): v[a], v[b] = min, max;   MN(a, b): v[a] = min only;   MX(a, b): v[b] = max only.
// Every index is a constant, so the window stays in registers (no scratch memory, no dynamic indexing).
#ifndef MRNAV_TVL1_MEDIAN_GLSL
#define MRNAV_TVL1_MEDIAN_GLSL

#define CX(a, b) { const vec2 lo_ = min(v[a], v[b]); v[b] = max(v[a], v[b]); v[a] = lo_; }
#define MN(a, b) v[a] = min(v[a], v[b]);
#define MX(a, b) v[b] = max(v[a], v[b]);

#define MEDIAN9_RESULT v[4]
#define MEDIAN9_NETWORK CX(0,1) CX(2,3) CX(4,5) CX(6,7) CX(0,2) CX(1,3) CX(4,6) CX(5,7) CX(1,2) \
  CX(5,6) CX(0,4) CX(1,5) CX(2,6) MN(3,7) CX(2,4) CX(3,5) MX(1,2) CX(3,4) MN(5,6) MX(0,8) MN(4,8) \
  MX(2,4) MN(3,5) MX(3,4)
#define MEDIAN25_RESULT v[12]
#define MEDIAN25_NETWORK CX(0,1) CX(2,3) CX(4,5) CX(6,7) CX(8,9) CX(10,11) CX(12,13) CX(14,15) \
  CX(16,17) CX(18,19) CX(20,21) CX(22,23) CX(0,2) CX(1,3) CX(4,6) CX(5,7) CX(8,10) CX(9,11) \
  CX(12,14) CX(13,15) CX(16,18) CX(17,19) CX(20,22) CX(21,23) CX(1,2) CX(5,6) CX(9,10) CX(13,14) \
  CX(17,18) CX(21,22) CX(0,4) CX(1,5) CX(2,6) CX(3,7) CX(8,12) CX(9,13) CX(10,14) CX(11,15) \
  CX(16,20) CX(17,21) CX(18,22) CX(19,23) CX(2,4) CX(3,5) CX(10,12) CX(11,13) CX(18,20) CX(19,21) \
  CX(1,2) CX(3,4) CX(5,6) CX(9,10) CX(11,12) CX(13,14) CX(17,18) CX(19,20) CX(21,22) CX(0,8) CX(1,9) \
  CX(2,10) CX(3,11) CX(4,12) CX(5,13) CX(6,14) MN(7,15) CX(16,24) CX(4,8) CX(5,9) CX(6,10) CX(7,11) \
  CX(20,24) CX(2,4) CX(3,5) CX(6,8) CX(7,9) CX(10,12) CX(11,13) CX(18,20) CX(19,21) CX(22,24) \
  CX(1,2) CX(3,4) CX(5,6) CX(7,8) CX(9,10) CX(11,12) MN(13,14) CX(17,18) CX(19,20) CX(21,22) \
  CX(23,24) MX(0,16) MX(1,17) MX(2,18) MX(3,19) MX(4,20) MX(5,21) MN(6,22) MN(7,23) MN(8,24) \
  MX(8,16) MX(9,17) MN(10,18) MN(11,19) MN(12,20) MN(13,21) MX(6,10) MX(7,11) MN(12,16) MN(13,17) \
  MX(10,12) MN(11,13) MX(11,12)

// The median of both flow components over the (2 kRadius + 1)^2 window at q (kRadius 1 or 2), taps
// clamped to the image, from the rg32f texel buffer named by TVL1_MEDIAN_SRC (both declared before the
// include). The loads are written out with constant indices so that the window lives in registers.
#ifdef TVL1_MEDIAN_SRC
vec2 tvl1_median_at(ivec2 q, int w, int h) {
  // Clamped column and row offsets of the window.
  const int xm2 = clamp(q.x - 2, 0, w - 1), xm1 = clamp(q.x - 1, 0, w - 1), x0 = q.x;
  const int xp1 = min(q.x + 1, w - 1), xp2 = min(q.x + 2, w - 1);
  const int ym2 = clamp(q.y - 2, 0, h - 1) * w, ym1 = clamp(q.y - 1, 0, h - 1) * w, y0 = q.y * w;
  const int yp1 = min(q.y + 1, h - 1) * w, yp2 = min(q.y + 2, h - 1) * w;
#define S(I) imageLoad(TVL1_MEDIAN_SRC, I).xy
  if (kRadius == 1) {
    vec2 v[9];
    v[0] = S(ym1 + xm1), v[1] = S(ym1 + x0), v[2] = S(ym1 + xp1);
    v[3] = S(y0 + xm1), v[4] = S(y0 + x0), v[5] = S(y0 + xp1);
    v[6] = S(yp1 + xm1), v[7] = S(yp1 + x0), v[8] = S(yp1 + xp1);
    MEDIAN9_NETWORK
    return MEDIAN9_RESULT;
  }
  vec2 v[25];
  v[0] = S(ym2 + xm2), v[1] = S(ym2 + xm1), v[2] = S(ym2 + x0), v[3] = S(ym2 + xp1), v[4] = S(ym2 + xp2);
  v[5] = S(ym1 + xm2), v[6] = S(ym1 + xm1), v[7] = S(ym1 + x0), v[8] = S(ym1 + xp1), v[9] = S(ym1 + xp2);
  v[10] = S(y0 + xm2), v[11] = S(y0 + xm1), v[12] = S(y0 + x0), v[13] = S(y0 + xp1), v[14] = S(y0 + xp2);
  v[15] = S(yp1 + xm2), v[16] = S(yp1 + xm1), v[17] = S(yp1 + x0), v[18] = S(yp1 + xp1), v[19] = S(yp1 + xp2);
  v[20] = S(yp2 + xm2), v[21] = S(yp2 + xm1), v[22] = S(yp2 + x0), v[23] = S(yp2 + xp1), v[24] = S(yp2 + xp2);
  MEDIAN25_NETWORK
  return MEDIAN25_RESULT;
#undef S
}
#endif

// The 2x2-block median of the quad kernels (tvl1_median_quad.comp, tvl1_dual_median_quad.comp) on levels
// of even width, from an rgba32f texel buffer of pixel pairs named by TVL1_MEDIAN_PAIRS (declared, with
// kRadius, before the include). tvl1_median_window loads the block's window, 3 texel loads per row of
// its 2 kRadius + 2 rows: c[j][k] = u at column x0 - 2 + k (k = 0 .. 5) of row y0 - kRadius + j
// (clamped), x0 = 2 tx; columns past the image repeat its first or last pixel, rows past kRadius * 2 + 1
// are unused. tvl1_median_block applies the selection network of tvl1_median_at to each pixel of the
// block: exactly the same values.
#ifdef TVL1_MEDIAN_PAIRS
void tvl1_median_window(int tx, int y0, int w, int h, out vec2 c[6][6]) {
  const int row = w / 2;  // texels per row
  const bool left = tx > 0, right = tx < row - 1;
  for (int j = 0; j < 2 * kRadius + 2; ++j) {
    const int t = clamp(y0 - kRadius + j, 0, h - 1) * row + tx;
    const vec4 m = imageLoad(TVL1_MEDIAN_PAIRS, t);
    const vec4 l = left ? imageLoad(TVL1_MEDIAN_PAIRS, t - 1) : m.xyxy;
    const vec4 r = right ? imageLoad(TVL1_MEDIAN_PAIRS, t + 1) : m.zwzw;
    c[j][0] = l.xy, c[j][1] = l.zw, c[j][2] = m.xy, c[j][3] = m.zw, c[j][4] = r.xy, c[j][5] = r.zw;
  }
}

// m[oy][ox]: the median at (x0 + ox, y0 + oy).
void tvl1_median_block(const vec2 c[6][6], out vec2 m[2][2]) {
  for (int oy = 0; oy < 2; ++oy)
    for (int ox = 0; ox < 2; ++ox) {
      if (kRadius == 1) {
        vec2 v[9];
        for (int j = 0; j < 3; ++j)
          for (int k = 0; k < 3; ++k) v[3 * j + k] = c[oy + j][1 + ox + k];
        MEDIAN9_NETWORK
        m[oy][ox] = MEDIAN9_RESULT;
      } else {
        vec2 v[25];
        for (int j = 0; j < 5; ++j)
          for (int k = 0; k < 5; ++k) v[5 * j + k] = c[oy + j][ox + k];
        MEDIAN25_NETWORK
        m[oy][ox] = MEDIAN25_RESULT;
      }
    }
}
#endif

#endif
