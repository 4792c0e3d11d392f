#version 450
#extension GL_GOOGLE_include_directive : require
// The flow u = (u1, u2) up one pyramid level (body and reference: common/tvl1_upsample.glsl).
#define TVL1_FORMAT rg32f
#include "tvl1_upsample.glsl"
