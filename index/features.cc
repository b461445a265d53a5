#include "index/features.h"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>

#include "core/json_util.h"

namespace fingersynth {

absl::Status FeatureSpec::Validate() const {
  if (samples < 2 || samples > 256) {
    return absl::InvalidArgumentError("features.samples must be in [2, 256]");
  }
  if (!(position_weight >= 0) || !std::isfinite(position_weight)) {
    return absl::InvalidArgumentError("features.position_weight must be finite and ≥ 0");
  }
  if (!(rotation_weight >= 0) || !std::isfinite(rotation_weight)) {
    return absl::InvalidArgumentError("features.rotation_weight must be finite and ≥ 0");
  }
  if (position_weight == 0 && rotation_weight == 0) {
    return absl::InvalidArgumentError("features: position_weight and rotation_weight are both 0");
  }
  if (up_axis < 0 || up_axis > 2)
    return absl::InvalidArgumentError("features.up_axis must be 0..2");
  if (!(pca_variance > 0 && pca_variance <= 1)) {
    return absl::InvalidArgumentError("features.pca_variance must be in (0, 1]");
  }
  if (max_dims < 1) return absl::InvalidArgumentError("features.max_dims must be ≥ 1");
  return absl::OkStatus();
}

std::string FeatureSpec::ToJson() const {
  nlohmann::json j = {{"samples", samples},
                      {"position_weight", position_weight},
                      {"rotation_weight", rotation_weight},
                      {"up_axis", up_axis},
                      {"pca_variance", pca_variance},
                      {"max_dims", max_dims},
                      {"layout",
                       "per sample: position·w_p/√n (3), rotation matrix·w_r/√n (9, "
                       "column-major)"}};
  return j.dump();
}

absl::StatusOr<FeatureSpec> FeatureSpec::FromJson(std::string_view json, const std::string& name) {
  FS_ASSIGN_OR_RETURN(nlohmann::json j, ParseJson(json, name));
  return FromJsonObject(j, name);
}

absl::StatusOr<FeatureSpec> FeatureSpec::FromJsonObject(const nlohmann::json& j,
                                                        const std::string& name) {
  FeatureSpec spec;
  JsonFields f(j, name);
  FS_RETURN_IF_ERROR(f.Integer("samples", &spec.samples, 2, 256));
  FS_RETURN_IF_ERROR(f.Number("position_weight", &spec.position_weight, 0, 1e9));
  FS_RETURN_IF_ERROR(f.Number("rotation_weight", &spec.rotation_weight, 0, 1e9));
  FS_RETURN_IF_ERROR(f.Integer("up_axis", &spec.up_axis, 0, 2));
  FS_RETURN_IF_ERROR(f.Number("pca_variance", &spec.pca_variance, 1e-9, 1));
  FS_RETURN_IF_ERROR(f.Integer("max_dims", &spec.max_dims, 1, 1 << 16));
  std::string layout;
  FS_RETURN_IF_ERROR(f.String("layout", &layout));
  FS_RETURN_IF_ERROR(f.Finish());
  FS_RETURN_IF_ERROR(WithContext(spec.Validate(), name));
  return spec;
}

Iso3 HeadingFrame(const Iso3& transform, int up_axis) {
  const Vec3 up = Vec3::Unit(up_axis);
  const Quat q(transform.linear());
  // Twist of q about `up` (swing–twist decomposition).
  const double along = q.vec().dot(up);
  Quat twist(q.w(), along * up.x(), along * up.y(), along * up.z());
  const double norm = twist.norm();
  if (norm < 1e-9) {
    twist = Quat::Identity();  // a half turn about a horizontal axis: no defined heading
  } else {
    twist.coeffs() /= norm;
  }
  Iso3 out = Iso3::Identity();
  out.linear() = twist.toRotationMatrix();
  out.translation() = transform.translation();
  return out;
}

Iso3 SegmentReferenceFrame(const Take& take, int hand, int collider, int begin, int t,
                           int up_axis) {
  if (collider >= 0) {
    const Collider& c = take.colliders[collider];
    Iso3 frame = take.ColliderPose(collider, t);
    frame.translate(c.geometry->bounds().center());
    return frame;
  }
  const TakeHand& h = take.hands[hand];
  const Motion& motion = take.motion_of(h);
  const int wrist = h.resolved.wrist;
  if (motion.skeleton().joint(wrist).parent < 0) {
    return HeadingFrame(motion.GlobalTransform(begin, wrist), up_axis);
  }
  int root = wrist;
  while (motion.skeleton().joint(root).parent >= 0) root = motion.skeleton().joint(root).parent;
  return HeadingFrame(motion.GlobalTransform(t, root), up_axis);
}

WristTrajectory SegmentWristTrajectory(const Take& take, int hand, int collider, int begin, int end,
                                       int up_axis) {
  const TakeHand& h = take.hands[hand];
  const Motion& motion = take.motion_of(h);
  WristTrajectory out;
  out.positions.reserve(end - begin);
  out.rotations.reserve(end - begin);
  for (int t = begin; t < end; ++t) {
    const Iso3 local = SegmentReferenceFrame(take, hand, collider, begin, t, up_axis).inverse() *
                       motion.GlobalTransform(t, h.resolved.wrist);
    out.positions.push_back(local.translation());
    Quat q(local.linear());
    q.normalize();
    if (!out.rotations.empty()) q = SameHemisphere(q, out.rotations.back());
    out.rotations.push_back(q);
  }
  return out;
}

std::vector<float> RawFeature(const WristTrajectory& trajectory, const FeatureSpec& spec) {
  const int n = trajectory.size();
  const int samples = spec.samples;
  std::vector<float> out;
  out.reserve(spec.raw_dim());
  const double scale = 1.0 / std::sqrt(static_cast<double>(samples));
  const double wp = spec.position_weight * scale, wr = spec.rotation_weight * scale;
  for (int k = 0; k < samples; ++k) {
    const double u = n <= 1 ? 0.0 : static_cast<double>(k) * (n - 1) / (samples - 1);
    const int i0 = std::min(static_cast<int>(std::floor(u)), std::max(n - 1, 0));
    const int i1 = std::min(i0 + 1, n - 1);
    const double a = u - i0;
    const Vec3 p = (1 - a) * trajectory.positions[i0] + a * trajectory.positions[i1];
    const Quat q = trajectory.rotations[i0].slerp(a, trajectory.rotations[i1]);
    const Eigen::Matrix3d r = q.toRotationMatrix();
    for (int d = 0; d < 3; ++d) out.push_back(static_cast<float>(wp * p[d]));
    for (int c = 0; c < 3; ++c) {
      for (int d = 0; d < 3; ++d) out.push_back(static_cast<float>(wr * r(d, c)));
    }
  }
  return out;
}

FeatureProjection FeatureProjection::Fit(const std::vector<float>& features, int rows, int raw_dim,
                                         const FeatureSpec& spec) {
  FeatureProjection p;
  p.raw_dim = raw_dim;
  p.dim = raw_dim;
  p.mean.assign(raw_dim, 0.0f);
  if (spec.pca_variance >= 1.0 && spec.max_dims >= raw_dim) return p;
  if (rows < 2) return p;
  Eigen::Map<const Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>> x(
      features.data(), rows, raw_dim);
  const Eigen::RowVectorXd mean = x.cast<double>().colwise().mean();
  const Eigen::MatrixXd centred = x.cast<double>().rowwise() - mean;
  const Eigen::MatrixXd cov = centred.transpose() * centred / (rows - 1);
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(cov);
  const Eigen::VectorXd values = eig.eigenvalues().reverse().cwiseMax(0.0);
  const Eigen::MatrixXd vectors = eig.eigenvectors().rowwise().reverse();
  const double total = values.sum();
  int keep = raw_dim;
  if (total > 0) {
    double acc = 0;
    keep = 0;
    while (keep < raw_dim && (acc < spec.pca_variance * total || keep == 0)) acc += values[keep++];
  }
  keep = std::min({keep, spec.max_dims, raw_dim});
  p.dim = keep;
  p.kept_variance = total > 0 ? values.head(keep).sum() / total : 1.0;
  for (int d = 0; d < raw_dim; ++d) p.mean[d] = static_cast<float>(mean[d]);
  p.basis.assign(static_cast<size_t>(raw_dim) * keep, 0.0f);
  for (int k = 0; k < keep; ++k) {
    // Fix the sign (eigenvectors are defined up to sign): the largest component is positive.
    Eigen::Index arg = 0;
    vectors.col(k).cwiseAbs().maxCoeff(&arg);
    const double sign = vectors(arg, k) < 0 ? -1.0 : 1.0;
    for (int d = 0; d < raw_dim; ++d) {
      p.basis[static_cast<size_t>(d) * keep + k] = static_cast<float>(sign * vectors(d, k));
    }
  }
  return p;
}

std::vector<float> FeatureProjection::Apply(const float* raw, int rows) const {
  std::vector<float> out(static_cast<size_t>(rows) * dim);
  if (basis.empty()) {
    std::copy(raw, raw + static_cast<size_t>(rows) * raw_dim, out.begin());
    return out;
  }
  std::vector<double> centred(raw_dim);
  for (int r = 0; r < rows; ++r) {
    const float* x = raw + static_cast<size_t>(r) * raw_dim;
    for (int d = 0; d < raw_dim; ++d) centred[d] = static_cast<double>(x[d]) - mean[d];
    for (int k = 0; k < dim; ++k) {
      double acc = 0;
      for (int d = 0; d < raw_dim; ++d) acc += centred[d] * basis[static_cast<size_t>(d) * dim + k];
      out[static_cast<size_t>(r) * dim + k] = static_cast<float>(acc);
    }
  }
  return out;
}

}  // namespace fingersynth
