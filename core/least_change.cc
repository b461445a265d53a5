#include "core/least_change.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "core/check.h"
#include "core/correction.h"
#include "core/ik.h"

namespace fingersynth {

absl::Status LeastChangeOptions::Validate() const {
  if (max_iterations < 1)
    return absl::InvalidArgumentError("least_change.max_iterations must be ≥ 1");
  if (max_planes < 1) return absl::InvalidArgumentError("least_change.max_planes must be ≥ 1");
  if (!(active_band_m > 0 && active_band_m < 1))
    return absl::InvalidArgumentError("least_change.active_band_m must be in (0, 1)");
  if (stall_iterations < 1)
    return absl::InvalidArgumentError("least_change.stall_iterations must be ≥ 1");
  if (!(progress_m >= 0 && std::isfinite(progress_m)))
    return absl::InvalidArgumentError("least_change.progress_m must be finite and ≥ 0");
  if (!(step_tolerance_rad > 0 && step_tolerance_rad < 1))
    return absl::InvalidArgumentError("least_change.step_tolerance_rad must be in (0, 1)");
  if (!(max_step_rad > 0 && max_step_rad <= kPi))
    return absl::InvalidArgumentError("least_change.max_step_rad must be in (0, π]");
  if (dual_sweeps < 1) return absl::InvalidArgumentError("least_change.dual_sweeps must be ≥ 1");
  if (!(dual_tolerance > 0 && std::isfinite(dual_tolerance)))
    return absl::InvalidArgumentError("least_change.dual_tolerance must be finite and > 0");
  if (!(fd_step_rad > 0 && fd_step_rad < 0.1))
    return absl::InvalidArgumentError("least_change.fd_step_rad must be in (0, 0.1)");
  if (!(constraint_softness >= 0 && std::isfinite(constraint_softness)))
    return absl::InvalidArgumentError("least_change.constraint_softness must be finite and ≥ 0");
  if (!(abduction_weight > 0 && std::isfinite(abduction_weight)))
    return absl::InvalidArgumentError("least_change.abduction_weight must be finite and > 0");
  if (!(base_joint_weight > 0 && std::isfinite(base_joint_weight)))
    return absl::InvalidArgumentError("least_change.base_joint_weight must be finite and > 0");
  return absl::OkStatus();
}

int SolveDiagonalQp(std::span<const double> w, std::span<const double> rows,
                    std::span<const double> rhs, std::span<const double> softness,
                    std::span<const double> lo, std::span<const double> hi, int max_sweeps,
                    double tolerance, std::span<double> x) {
  const size_t n = w.size(), m = rhs.size();
  FS_DCHECK(rows.size() == m * n && softness.size() == m && lo.size() == n && hi.size() == n &&
            x.size() == n);
  // x = W⁻¹ (Aᵀλ + λ_lo − λ_hi); each coordinate step maximises the dual in one multiplier.
  thread_local std::vector<double> lambda, lambda_lo, lambda_hi, denom;
  lambda.assign(m, 0.0);
  lambda_lo.assign(n, 0.0);
  lambda_hi.assign(n, 0.0);
  denom.assign(m, 0.0);
  std::fill(x.begin(), x.end(), 0.0);
  for (size_t i = 0; i < m; ++i) {
    double d = softness[i];
    for (size_t k = 0; k < n; ++k) d += rows[i * n + k] * rows[i * n + k] / w[k];
    denom[i] = d;
  }
  int sweep = 0;
  while (sweep < max_sweeps) {
    ++sweep;
    double moved = 0;
    for (size_t i = 0; i < m; ++i) {
      if (!(denom[i] > 0)) continue;  // an all-zero hard row: nothing any x can do
      const double* a = &rows[i * n];
      double ax = 0;
      for (size_t k = 0; k < n; ++k) ax += a[k] * x[k];
      const double next =
          std::max(0.0, lambda[i] + (rhs[i] - ax - softness[i] * lambda[i]) / denom[i]);
      const double d = next - lambda[i];
      if (d == 0) continue;
      lambda[i] = next;
      for (size_t k = 0; k < n; ++k) {
        const double dx = a[k] * d / w[k];
        x[k] += dx;
        moved = std::max(moved, std::abs(dx));
      }
    }
    for (size_t k = 0; k < n; ++k) {
      const double nlo = std::max(0.0, lambda_lo[k] + (lo[k] - x[k]) * w[k]);
      x[k] += (nlo - lambda_lo[k]) / w[k];
      lambda_lo[k] = nlo;
      const double nhi = std::max(0.0, lambda_hi[k] + (x[k] - hi[k]) * w[k]);
      const double dx = -(nhi - lambda_hi[k]) / w[k];
      x[k] += dx;
      moved = std::max(moved, std::abs(dx));
      lambda_hi[k] = nhi;
    }
    if (moved <= tolerance) break;
  }
  // The bounds are hard: a last projection removes what the unfinished ascent left outside them.
  for (size_t k = 0; k < n; ++k) x[k] = std::clamp(x[k], lo[k], hi[k]);
  return sweep;
}

namespace {

// One unknown: a limit angle of one joint.
struct Variable {
  int joint;
  bool abduction;  // else flexion
};

struct Plane {
  int bone;
  Vec3 local;        // the axis point in the bone's joint frame
  Vec3 surface;      // world
  Vec3 normal;       // world, outward
  double clearance;  // required n·(p − surface): radius + margin
};

// A point of the solve: the change, the pose, and the capsule queries there.
struct Hit {
  int capsule;
  const PlacedCollider* collider;
  CapsulePenetration p;  // in the collider's frame
};
struct Point {
  std::vector<double> delta;
  std::vector<Quat> q;
  std::vector<Iso3> frames;
  std::vector<Capsule> capsules;
  std::vector<Hit> hits;  // pairs within the active band
  double depth = 0;       // deepest penetration
  double change = 0;      // Σ w Δ²
};

struct Workspace {
  Point cur, trial;
  std::vector<char> watched;  // bones that have penetrated: constrained from then on
  std::vector<Plane> planes;
  std::vector<double> rows, rhs, soft, qp_lo, qp_hi, probe;
  std::vector<Quat> qd;
  std::vector<Iso3> frames_d;
  std::vector<Vec3> points;
  void Start(size_t nv, int bones) {
    watched.assign(bones, 0);
    qp_lo.resize(nv);
    qp_hi.resize(nv);
  }
};

struct Solver {
  const HandModel& model;
  int finger;
  const Iso3& base;
  const FingerChainModel& chain;
  int n;
  std::vector<Variable>& vars;   // per-thread scratch, filled by SolveLeastChange
  std::vector<LimitAngles>& x0;  // the same
  const std::vector<Quat>& q0;
  double palm_fraction;
  CapsuleQueryOptions capsule_options;

  // The pose at x0 + delta: joints without a change keep their original rotation exactly.
  void Pose(std::span<const double> delta, std::vector<Quat>* q) const {
    *q = q0;
    thread_local std::vector<LimitAngles> x;
    x = x0;
    thread_local std::vector<char> moved;
    moved.assign(n, 0);
    for (size_t k = 0; k < vars.size(); ++k) {
      if (delta[k] == 0) continue;
      (vars[k].abduction ? x[vars[k].joint].abd : x[vars[k].joint].flex) += delta[k];
      moved[vars[k].joint] = 1;
    }
    for (int j = 0; j < n; ++j)
      if (moved[j]) (*q)[j] = ComposeFromLimit(chain.limits[j], x[j]);
  }

  // Joint frames F_0 … F_{n-1} of a pose.
  void Frames(const std::vector<Quat>& q, std::vector<Iso3>* frames) const {
    frames->resize(n);
    Iso3 f = base;
    for (int j = 0; j < n; ++j) {
      f = f * Eigen::Translation3d(chain.offsets[j]) * q[j];
      (*frames)[j] = f;
    }
  }

  // The bone's point at parameter s (0 = its joint, 1 = the next joint or the tip), in the joint's
  // frame.
  Vec3 BonePoint(int bone, double s) const {
    return s * (bone + 1 < n ? chain.offsets[bone + 1] : chain.tip_offset);
  }

  // Poses p->delta and asks every bone's capsule against every collider (1 and 2 of the file
  // comment); penetrating bones become watched.
  void Evaluate(std::span<const PlacedCollider> colliders, const CapsuleQueryOptions& capsule,
                double tolerance_m, double band_m, std::span<const double> w, Workspace* ws,
                Point* p) const {
    Pose(p->delta, &p->q);
    Frames(p->q, &p->frames);
    ChainPositions(chain, base, p->q, &ws->points);
    p->capsules.clear();
    model.FingerCapsules(finger, ws->points, &p->capsules);
    for (Capsule& c : p->capsules)
      if (c.bone == 0) c.a += palm_fraction * (c.b - c.a);
    p->depth = 0;
    p->hits.clear();
    for (int i = 0; i < static_cast<int>(p->capsules.size()); ++i) {
      const Capsule& c = p->capsules[i];
      for (const PlacedCollider& pc : colliders) {
        const CapsulePenetration r =
            pc.geometry->Capsule(pc.inverse * c.a, pc.inverse * c.b, c.radius, capsule);
        p->depth = std::max(p->depth, r.depth);
        if (r.depth > tolerance_m) ws->watched[c.bone] = 1;
        if (r.clearance < band_m) p->hits.push_back({i, &pc, r});
      }
    }
    p->change = 0;
    for (size_t k = 0; k < w.size(); ++k) p->change += w[k] * p->delta[k] * p->delta[k];
  }

  // 3: the tangent planes of the watched bones' hits at p.
  void Planes(const Point& p, double contact_margin_m, const LeastChangeOptions& options,
              Workspace* ws) const {
    CapsuleQueryOptions exact = capsule_options;
    exact.cull_with_bounds = false;
    ws->planes.clear();
    for (const Hit& h : p.hits) {
      const Capsule& c = p.capsules[h.capsule];
      if (!ws->watched[c.bone]) continue;
      CapsulePenetration r = h.p;
      // Culled by the bounds yet within the band (rare): ask again for the surface point.
      if (r.culled) {
        r = h.collider->geometry->Capsule(h.collider->inverse * c.a, h.collider->inverse * c.b,
                                          c.radius, exact);
      }
      // Answered by a distance grid (clear by more than its error, yet within the band): the
      // plane's point and normal from one exact query at the deepest axis point, unless the
      // caller asked for grid answers throughout.
      if (!capsule_options.approximate && r.surface.face < 0 &&
          h.collider->geometry->grid() != nullptr && r.clearance < options.active_band_m) {
        r.surface = h.collider->geometry->Query(r.axis_point);
        r.clearance = r.surface.signed_distance - c.radius;
      }
      if (!(r.clearance < options.active_band_m)) continue;
      if (ws->planes.size() >= static_cast<size_t>(options.max_planes)) break;
      const double s = c.bone == 0 ? palm_fraction + r.s * (1 - palm_fraction) : r.s;
      ws->planes.push_back(Plane{c.bone, BonePoint(c.bone, s), h.collider->pose * r.surface.closest,
                                 h.collider->pose.linear() * r.surface.normal,
                                 c.radius + contact_margin_m});
    }
  }

  // 4: rows·δ' ≥ rhs, the planes linearized at p: n·q(δ') ≈ n·q(δ) + g·(δ' − δ), g by forward
  // differences (one forward kinematics per unknown).
  void Linearize(const Point& p, const LeastChangeOptions& options, Workspace* ws) const {
    const size_t m = ws->planes.size(), nv = vars.size();
    ws->rows.assign(m * nv, 0.0);
    ws->rhs.resize(m);
    ws->soft.assign(m, options.constraint_softness);
    for (size_t i = 0; i < m; ++i) {
      const Plane& pl = ws->planes[i];
      ws->rhs[i] = pl.clearance - pl.normal.dot(p.frames[pl.bone] * pl.local - pl.surface);
    }
    for (size_t k = 0; k < nv && m > 0; ++k) {
      ws->probe = p.delta;
      ws->probe[k] += options.fd_step_rad;
      Pose(ws->probe, &ws->qd);
      Frames(ws->qd, &ws->frames_d);
      for (size_t i = 0; i < m; ++i) {
        const Plane& pl = ws->planes[i];
        if (vars[k].joint > pl.bone) continue;  // distal joints do not move the point
        const double g =
            pl.normal.dot(ws->frames_d[pl.bone] * pl.local - p.frames[pl.bone] * pl.local) /
            options.fd_step_rad;
        ws->rows[i * nv + k] = g;
        ws->rhs[i] += g * p.delta[k];
      }
    }
  }
};

}  // namespace

void SolveLeastChange(const HandModel& model, int finger, const Iso3& base,
                      const std::vector<Quat>& rotations, std::span<const PlacedCollider> colliders,
                      double tolerance_m, double contact_margin_m, double palm_fraction,
                      const CapsuleQueryOptions& capsule, const LeastChangeOptions& options,
                      LeastChangeResult* out) {
  const FingerChainModel& chain = model.chain(finger);
  // Per-thread scratch: the solve runs for every penetrating finger of every frame of step 7.
  thread_local std::vector<Variable> vars;
  thread_local std::vector<LimitAngles> x0;
  thread_local std::vector<double> w, lo, hi;
  vars.clear(), w.clear(), lo.clear(), hi.clear();
  x0.assign(chain.size(), LimitAngles{});
  Solver sv{model, finger, base, chain, chain.size(), vars, x0, rotations, palm_fraction, capsule};
  for (int j = 0; j < sv.n; ++j) {
    const JointLimit& lim = chain.limits[j];
    if (lim.kind == JointLimit::Kind::kFree) continue;
    sv.x0[j] = DecomposeForLimit(lim, rotations[j]);
    const double wj = j == 0 ? options.base_joint_weight : 1.0;
    // The limits, widened to include the original pose (a capture outside them keeps its angle
    // unless the correction has to move it).
    sv.vars.push_back({j, false});
    w.push_back(wj);
    lo.push_back(std::min(lim.flex_min, sv.x0[j].flex) - sv.x0[j].flex);
    hi.push_back(std::max(lim.flex_max, sv.x0[j].flex) - sv.x0[j].flex);
    if (lim.kind == JointLimit::Kind::kTwoAxis) {
      sv.vars.push_back({j, true});
      w.push_back(wj * options.abduction_weight);
      lo.push_back(std::min(lim.abd_min, sv.x0[j].abd) - sv.x0[j].abd);
      hi.push_back(std::max(lim.abd_max, sv.x0[j].abd) - sv.x0[j].abd);
    }
  }
  const size_t nv = sv.vars.size();
  thread_local Workspace ws;
  ws.Start(nv, model.num_bones(finger));
  out->rotations = rotations;
  out->iterations = 0;
  out->planes = 0;
  // The current point (accepted) and a trial point, each with its pose, queries and measures.
  Point& cur = ws.cur;
  Point& trial = ws.trial;
  cur.delta.assign(nv, 0.0);
  sv.Evaluate(colliders, capsule, tolerance_m, options.active_band_m, w, &ws, &cur);
  out->depth = out->initial_depth = cur.depth;
  if (!(cur.depth > tolerance_m) || nv == 0) return;
  double radius = options.max_step_rad;  // trust region
  int rejected = 0;                      // trials rejected in a row
  for (int it = 0; it < options.max_iterations; ++it) {
    ++out->iterations;
    // 3. The planes of the current point's watched bones.
    sv.Planes(cur, contact_margin_m, options, &ws);
    out->planes += static_cast<int>(ws.planes.size());
    // 4. Linearize and solve the QP within the trust region.
    sv.Linearize(cur, options, &ws);
    for (size_t k = 0; k < nv; ++k) {
      ws.qp_lo[k] = std::max(lo[k], cur.delta[k] - radius);
      ws.qp_hi[k] = std::min(hi[k], cur.delta[k] + radius);
    }
    trial.delta.resize(nv);
    SolveDiagonalQp(w, ws.rows, ws.rhs, ws.soft, ws.qp_lo, ws.qp_hi, options.dual_sweeps,
                    options.dual_tolerance, trial.delta);
    double step = 0;
    for (size_t k = 0; k < nv; ++k) step = std::max(step, std::abs(trial.delta[k] - cur.delta[k]));
    if (step <= options.step_tolerance_rad) break;  // converged (or stuck): nothing left to try
    sv.Evaluate(colliders, capsule, tolerance_m, options.active_band_m, w, &ws, &trial);
    // Accept a trial that penetrates less (while not clear) or changes less and stays clear.
    const bool cur_clear = cur.depth <= tolerance_m;
    const bool trial_clear = trial.depth <= tolerance_m;
    const bool better = cur_clear ? trial_clear && trial.change < cur.change
                                  : trial_clear || trial.depth < cur.depth - options.progress_m;
    if (better) {
      std::swap(cur, trial);
      radius = std::min(options.max_step_rad, 2 * radius);
      // Clear and the change moved by less than the tolerance: settled.
      if (cur_clear &&
          std::abs(std::sqrt(trial.change) - std::sqrt(cur.change)) <= options.step_tolerance_rad)
        break;
      rejected = 0;
    } else {
      radius = 0.5 * std::min(radius, step);
      if (radius <= options.step_tolerance_rad) break;
      // Not clear and no progress for a while: the joints cannot remove this penetration here.
      if (!cur_clear && ++rejected >= options.stall_iterations) break;
    }
  }
  out->rotations = cur.q;
  out->depth = cur.depth;
}

}  // namespace fingersynth
