#include "mrnav/ego/bases.hpp"

#include <cmath>
#include <cstring>

#include <fmt/core.h>

#include "mrnav/core/error.hpp"
#include "mrnav/core/io.hpp"
#include "mrnav/ego/camera_model.hpp"
#include "mrnav/ego/ref.hpp"
#include "mrnav/vision/ref.hpp"

namespace mrnav::ego {
namespace {

constexpr char kMagic[8] = {'M', 'R', 'N', 'A', 'V', 'B', 'A', 'S'};
constexpr uint32_t kVersion = 1;

template <class T>
void put(std::string& out, const T& v) {
  out.append(reinterpret_cast<const char*>(&v), sizeof(T));
}

class Reader {
 public:
  Reader(const std::string& data, const std::filesystem::path& path) : d_(data), path_(path) {}
  template <class T>
  T get(const char* what) {
    if (pos_ + sizeof(T) > d_.size())
      throw InputError(fmt::format("{}: truncated bases file (reading {} at byte {})", path_.string(), what, pos_));
    T v;
    std::memcpy(&v, d_.data() + pos_, sizeof(T));
    pos_ += sizeof(T);
    return v;
  }
  std::string bytes(size_t n, const char* what) {
    if (pos_ + n > d_.size())
      throw InputError(fmt::format("{}: truncated bases file (reading {} at byte {})", path_.string(), what, pos_));
    std::string s = d_.substr(pos_, n);
    pos_ += n;
    return s;
  }
  size_t left() const { return d_.size() - pos_; }

 private:
  const std::string& d_;
  const std::filesystem::path& path_;
  size_t pos_ = 0;
};

bool close(double a, double b) { return std::abs(a - b) <= 1e-6 * std::max(1.0, std::abs(b)); }

}  // namespace

const char* to_string(BasisSource s) {
  switch (s) {
    case BasisSource::Prior: return "prior";
    case BasisSource::Learned: return "learned";
    case BasisSource::Depth: return "depth";
  }
  return "?";
}

Bases prior_bases(const Intrinsics& k, const std::optional<CameraMount>& mount, const PriorParams& p) {
  if (!(p.constant_depth > 0)) throw InputError("bases prior: constant depth must be positive");
  Bases b;
  b.intrinsics = k;
  b.rho = ImageF(k.width, k.height, static_cast<float>(1.0 / p.constant_depth));
  b.information = ImageF(k.width, k.height, 0.0f);
  b.source = BasisSource::Prior;
  b.metric = mount.has_value();
  if (!mount) {
    b.description = fmt::format("constant depth {:g} m (no camera mount: no floor plane, no metric scale)",
                                p.constant_depth);
    return b;
  }
  const CameraModel cam(k);
  const Eigen::Matrix3d r_rc = robot_from_camera_rotation(mount->tilt);
  for (int y = 0; y < k.height; ++y)
    for (int x = 0; x < k.width; ++x) {
      const auto n = cam.normalized(x, y);
      if (!n) continue;
      const double down = (r_rc * Eigen::Vector3d(n->x(), n->y(), 1.0)).z();  // robot-frame z of the ray (z = 1)
      if (down < 0 && mount->height > 0) b.rho(x, y) = std::max(b.rho(x, y), static_cast<float>(-down / mount->height));
    }
  b.description = fmt::format("floor plane from the mount ({:g} m high, tilt {:g} deg) capped by {:g} m",
                              mount->height, rad2deg(mount->tilt), p.constant_depth);
  return b;
}

Bases depth_bases(const ImageF& depth, const Bases& fallback) {
  if (!depth.same_size(fallback.rho))
    throw InputError(fmt::format("depth image is {}x{}, the camera {}x{}", depth.width(), depth.height(),
                                 fallback.rho.width(), fallback.rho.height()));
  Bases b = fallback;
  b.source = BasisSource::Depth;
  b.metric = true;
  size_t used = 0;
  for (size_t i = 0; i < depth.size(); ++i)
    if (depth[i] > 0 && std::isfinite(depth[i])) b.rho[i] = 1.0f / depth[i], ++used;
  b.description = fmt::format("depth image ({:.0f}% of pixels; {} elsewhere)", 100.0 * double(used) / double(depth.size()),
                              fallback.description);
  return b;
}

void save_bases(const std::filesystem::path& path, const Bases& b) {
  const auto& k = b.intrinsics;
  if (b.rho.width() != k.width || b.rho.height() != k.height || !b.information.same_size(b.rho))
    throw Error("save_bases: image sizes do not match the intrinsics");
  std::string out(kMagic, sizeof(kMagic));
  put(out, kVersion);
  put(out, static_cast<uint32_t>(k.width));
  put(out, static_cast<uint32_t>(k.height));
  for (double v : {k.fx, k.fy, k.cx, k.cy}) put(out, v);
  for (double v : k.distortion) put(out, v);
  put(out, static_cast<uint32_t>(b.source));
  put(out, static_cast<uint32_t>(b.metric ? 1 : 0));
  put(out, static_cast<uint32_t>(b.description.size()));
  out += b.description;
  out.append(reinterpret_cast<const char*>(b.rho.data()), b.rho.bytes());
  out.append(reinterpret_cast<const char*>(b.information.data()), b.information.bytes());
  io::write_file_atomic(path, out.data(), out.size());
}

Bases load_bases(const std::filesystem::path& path, const Intrinsics& expected) {
  const std::string data = io::read_text(path);
  Reader r(data, path);
  if (r.bytes(sizeof(kMagic), "the magic") != std::string(kMagic, sizeof(kMagic)))
    throw InputError(fmt::format("{}: not a mrnav bases file (it does not start with MRNAVBAS)", path.string()));
  const auto version = r.get<uint32_t>("the version");
  if (version != kVersion)
    throw InputError(fmt::format("{}: bases file version {}, this mrnav reads version {}", path.string(), version,
                                 kVersion));
  Bases b;
  auto& k = b.intrinsics;
  k.width = static_cast<int>(r.get<uint32_t>("the width"));
  k.height = static_cast<int>(r.get<uint32_t>("the height"));
  k.fx = r.get<double>("fx"), k.fy = r.get<double>("fy"), k.cx = r.get<double>("cx"), k.cy = r.get<double>("cy");
  for (auto& d : k.distortion) d = r.get<double>("the distortion");
  const auto source = r.get<uint32_t>("the source");
  if (source > 2) throw InputError(fmt::format("{}: unknown basis source {}", path.string(), source));
  b.source = static_cast<BasisSource>(source);
  b.metric = r.get<uint32_t>("the metric flag") != 0;
  b.description = r.bytes(r.get<uint32_t>("the description length"), "the description");
  if (k.width != expected.width || k.height != expected.height)
    throw InputError(fmt::format("{}: bases learned for {}x{} images, but the camera is {}x{}", path.string(), k.width,
                                 k.height, expected.width, expected.height));
  if (!close(k.fx, expected.fx) || !close(k.fy, expected.fy) || !close(k.cx, expected.cx) || !close(k.cy, expected.cy))
    throw InputError(fmt::format("{}: bases learned for a camera with fx {:g} fy {:g} cx {:g} cy {:g}, but this camera "
                                 "has fx {:g} fy {:g} cx {:g} cy {:g}",
                                 path.string(), k.fx, k.fy, k.cx, k.cy, expected.fx, expected.fy, expected.cx,
                                 expected.cy));
  for (size_t i = 0; i < 5; ++i)
    if (!close(k.distortion[i], expected.distortion[i]))
      throw InputError(fmt::format("{}: bases learned for another lens distortion (coefficient {}: {:g}, camera {:g})",
                                   path.string(), i, k.distortion[i], expected.distortion[i]));
  const size_t n = static_cast<size_t>(k.width) * static_cast<size_t>(k.height);
  if (r.left() != 2 * n * sizeof(float))
    throw InputError(fmt::format("{}: {} bytes of pixel data, expected {} for {}x{}", path.string(), r.left(),
                                 2 * n * sizeof(float), k.width, k.height));
  b.rho = ImageF(k.width, k.height);
  b.information = ImageF(k.width, k.height);
  for (size_t i = 0; i < n; ++i) b.rho[i] = r.get<float>("rho");
  for (size_t i = 0; i < n; ++i) b.information[i] = r.get<float>("information");
  for (size_t i = 0; i < n; ++i)
    if (!std::isfinite(b.rho[i]) || !std::isfinite(b.information[i]) || b.rho[i] < 0)
      throw InputError(fmt::format("{}: pixel ({}, {}) holds an invalid value", path.string(), i % size_t(k.width),
                                   i / size_t(k.width)));
  return b;
}

BasisLearner::BasisLearner(const Intrinsics& k)
    : k_(k), nmap_(k.distorted() ? normalized_map(k) : std::vector<float>{}), sum_a2_(k.width, k.height, 0.0),
      sum_a2_rho_(k.width, k.height, 0.0) {}

void BasisLearner::add_pair(const FlowField& flow, const Motion& motion) {
  if (flow.width() != k_.width || flow.height() != k_.height)
    throw InputError(fmt::format("bases learn: flow is {}x{}, the camera {}x{}", flow.width(), flow.height(), k_.width,
                                 k_.height));
  const ref::Camera cam{CameraModel(k_), nmap_.empty() ? nullptr : &nmap_};
  const Transfer xf = Transfer::of(motion);
  const FlowField trans = ref::rotational_subtraction(flow, cam, xf, true, motion.rotation);
  // Measurements with unit flow variance: var = 1 / |a|^2, so 1 / var is the pixel's information.
  const ref::DepthUpdateParams p{.sigma_flow2 = 1.0, .a_min2 = 1e-6, .chi2_gate = 1e30, .reset_count = 1};
  DepthState prior(size_t(k_.width) * size_t(k_.height), Eigen::Vector4f::Zero()), fused;
  std::vector<Eigen::Vector2f> measured;
  ref::inverse_depth_update(trans, cam, xf, prior, p, fused, measured);
  for (size_t i = 0; i < measured.size(); ++i) {
    if (!(measured[i].y() > 0) || !std::isfinite(measured[i].x())) continue;
    const double a2 = 1.0 / measured[i].y();
    sum_a2_[i] += a2;
    sum_a2_rho_[i] += a2 * measured[i].x();
  }
  ++pairs_;
}

Bases BasisLearner::finish(const Bases& prior, const LearnParams& p) const {
  if (!prior.rho.same_size(sum_a2_)) throw Error("bases learn: prior for another image size");
  double mean = 0;
  for (double v : sum_a2_.pixels()) mean += v;
  mean /= double(sum_a2_.size());
  const double lambda = std::max(p.lambda_rel * mean, 1e-12);
  Bases b = prior;
  b.source = BasisSource::Learned;
  b.metric = true;
  ImageF rho(k_.width, k_.height), info(k_.width, k_.height);
  for (size_t i = 0; i < rho.size(); ++i) {
    rho[i] = static_cast<float>(std::max((sum_a2_rho_[i] + lambda * prior.rho[i]) / (sum_a2_[i] + lambda), 0.0));
    info[i] = static_cast<float>(sum_a2_[i]);
  }
  if (p.smooth_sigma > 0) {
    // Normalised convolution: smooth information * rho and information, divide.
    ImageF wr(k_.width, k_.height), w(k_.width, k_.height);
    for (size_t i = 0; i < rho.size(); ++i) w[i] = static_cast<float>(info[i] + lambda), wr[i] = w[i] * rho[i];
    const ImageF swr = vision::ref::gaussian(wr, p.smooth_sigma), sw = vision::ref::gaussian(w, p.smooth_sigma);
    for (size_t i = 0; i < rho.size(); ++i) rho[i] = sw[i] > 0 ? swr[i] / sw[i] : rho[i];
  }
  b.rho = rho;
  b.information = info;
  b.description = fmt::format("learned from {} frame pairs (lambda {:g} x mean information, smoothing {:g} px) over "
                              "the prior: {}",
                              pairs_, p.lambda_rel, p.smooth_sigma, prior.description);
  return b;
}

}  // namespace mrnav::ego
