#version 450
#extension GL_GOOGLE_include_directive : require
#include "tvl1_sample.glsl"
// Up one pyramid level for packed per-pixel vectors of kChannels floats (specialization constant 3, 2 or
// 4): dst(x, y) = gain * src(x * scale_x, y * scale_y), each channel bicubic (constant 4 = 1) or
// bilinear, taps clamped to the image (computed once for all channels). For the flow u = (u1, u2) this is
// IPOL's zoom_in followed by the 1/zoom scaling; for the dual variable p (4 channels, bilinear, gain 1)
// it keeps |p| <= 1.
// CPU reference: vision::ref::resample per channel (double).
layout(local_size_x_id = 0, local_size_y_id = 1, local_size_z_id = 2) in;
layout(constant_id = 3) const int kChannels = 2;
layout(constant_id = 4) const bool kBicubic = true;

layout(set = 0, binding = 0) readonly buffer Src { float src[]; };
layout(set = 0, binding = 1) writeonly buffer Dst { float dst[]; };
layout(push_constant) uniform Push {
  int src_width;
  int src_height;
  int dst_width;
  int dst_height;
  float scale_x;
  float scale_y;
  float gain;
} pc;

void main() {
  const ivec2 q = ivec2(gl_GlobalInvocationID.xy);
  if (q.x >= pc.dst_width || q.y >= pc.dst_height) return;
  const Taps t = sample_taps(kBicubic, float(q.x) * pc.scale_x, float(q.y) * pc.scale_y, pc.src_width,
                             pc.src_height, pc.src_width);
  const int o = (q.y * pc.dst_width + q.x) * kChannels;
  for (int c = 0; c < kChannels; ++c) dst[o + c] = pc.gain * TVL1_SAMPLE(kBicubic, src, t, kChannels, c);
}
