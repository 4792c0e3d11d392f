// The pointwise parts of the TV-L1 primal and dual steps (IPOL tvl1flow_lib.c), shared by
// tvl1_primal.comp, tvl1_dual.comp, tvl1_dual_primal.comp and tvl1_solve_small.comp so that every
// path computes the same values the same way. Layout: u = (u1, u2), p = (p11, p12, p21, p22),
// terms = (I1wx, I1wy, rho_c, 0). CPU reference: vision::ref::tvl1_primal / tvl1_dual (double).
#ifndef MRNAV_TVL1_STEPS_GLSL
#define MRNAV_TVL1_STEPS_GLSL

// Primal: the data-term thresholding of u = a (lt = lambda theta), then u = v + theta div p.
vec2 tvl1_primal_u(vec2 a, vec4 t, vec2 div, float lt, float theta) {
  const vec2 g = t.xy;
  const float g2 = g.x * g.x + g.y * g.y;
  const float rho = t.z + g.x * a.x + g.y * a.y;
  vec2 d = vec2(0.0);
  if (rho < -lt * g2) {
    d = lt * g;
  } else if (rho > lt * g2) {
    d = -lt * g;
  } else if (g2 >= 1e-10) {
    d = (-rho / g2) * g;
  }
  return a + d + theta * div;
}

// Dual: Chambolle's projection of p given the forward differences dx, dy of (u1, u2) (taut = tau / theta).
vec4 tvl1_dual_p(vec4 p, vec2 dx, vec2 dy, float taut) {
  const float n1 = 1.0 + taut * sqrt(dx.x * dx.x + dy.x * dy.x);
  const float n2 = 1.0 + taut * sqrt(dx.y * dx.y + dy.y * dy.y);
  return (p + taut * vec4(dx.x, dy.x, dx.y, dy.y)) / vec4(n1, n1, n2, n2);
}

#endif
