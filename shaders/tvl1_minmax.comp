#version 450
#extension GL_GOOGLE_include_directive : require
// Joint [min, max] of two images for the TV-L1 normalisation, in two passes over a 1D workgroup of a
// power-of-two size:
//   kFinal = false: workgroup g reduces a grid-stride share of a[] and b[] (pc.count pixels each) and
//                   writes partials[2g] = min, partials[2g + 1] = max;
//   kFinal = true:  one workgroup reduces pc.count such pairs and writes stats = {lo, gain} with
//                   gain = 255 / (max - min), or {0, 1} when both images are flat.
// CPU reference: vision::ref::tvl1_joint_range.
layout(local_size_x_id = 0, local_size_y_id = 1, local_size_z_id = 2) in;
layout(constant_id = 3) const bool kFinal = false;

layout(set = 0, binding = 0, r32f) uniform readonly restrict imageBuffer a;  // texel buffers (gpu/kernel.hpp)
layout(set = 0, binding = 1, r32f) uniform readonly restrict imageBuffer b;
layout(set = 0, binding = 2) buffer Partials { float partials[]; };
layout(set = 0, binding = 3) writeonly buffer Stats { float stats[]; };
layout(push_constant) uniform Push {
  int count;
} pc;

const uint kInvocations = gl_WorkGroupSize.x;
shared float s_lo[kInvocations];
shared float s_hi[kInvocations];

void main() {
  const uint l = gl_LocalInvocationIndex;
  float lo = 3.4e38, hi = -3.4e38;
  if (kFinal) {
    for (int k = int(l); k < pc.count; k += int(kInvocations)) {
      lo = min(lo, partials[2 * k]);
      hi = max(hi, partials[2 * k + 1]);
    }
  } else {
    const int stride = int(gl_NumWorkGroups.x * kInvocations);
    for (int k = int(gl_GlobalInvocationID.x); k < pc.count; k += stride) {
      const float ak = imageLoad(a, k).x, bk = imageLoad(b, k).x;
      lo = min(lo, min(ak, bk));
      hi = max(hi, max(ak, bk));
    }
  }
  s_lo[l] = lo;
  s_hi[l] = hi;
  barrier();
  for (uint s = kInvocations / 2; s > 0; s /= 2) {
    if (l < s) {
      s_lo[l] = min(s_lo[l], s_lo[l + s]);
      s_hi[l] = max(s_hi[l], s_hi[l + s]);
    }
    barrier();
  }
  if (l != 0) return;
  if (!kFinal) {
    partials[2 * gl_WorkGroupID.x] = s_lo[0];
    partials[2 * gl_WorkGroupID.x + 1] = s_hi[0];
  } else if (s_hi[0] > s_lo[0]) {
    stats[0] = s_lo[0];
    stats[1] = 255.0 / (s_hi[0] - s_lo[0]);
  } else {
    stats[0] = 0.0;
    stats[1] = 1.0;
  }
}
