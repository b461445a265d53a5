// Conversions between core types and the fingersynth.v1 messages they travel in: takes, motions,
// meshes, transforms, wrist trajectories, sides and the synthesis options. Exact: doubles are
// copied bit for bit and transforms travel as matrices, so a take loaded by a client, sent and
// rebuilt by the server is the take the client loaded (the integration tests compare synthesis
// results for identity). The requests and responses of each RPC are proto/convert_rpc.h's.
//
// The message → core direction is the server's input validation: every error is InvalidArgument
// and names the field path and, for bulk arrays, the frame and channel:
//   take.motions[1].channels: frame 12, channel 3 (Yrotation of joint 'LeftHand') is not a finite
//   number
// Limits give ResourceExhausted; a catalog class the server cannot resolve FailedPrecondition.
#pragma once

#include <functional>
#include <memory>
#include <string>

#include "core/take.h"
#include "fingersynth/v1/fingersynth.pb.h"
#include "index/features.h"
#include "synth/options.h"

namespace fingersynth::proto {

namespace pb = ::fingersynth::v1;

// --- core → message (clients) ---
void TransformToProto(const Iso3& t, pb::Transform* out);
void Vec3ToProto(const Vec3& v, pb::Vec3* out);
absl::StatusOr<Vec3> Vec3FromProto(const pb::Vec3& v, const std::string& field);  // finite
void SkeletonToProto(const Skeleton& skeleton, pb::Skeleton* out);
void MotionToProto(const Motion& motion, const std::string& id, pb::Motion* out);
void HandMapToProto(const HandMap& map, Side side, const std::string& motion_id, pb::HandSpec* out);
void MeshToProto(const TriangleMesh& mesh, pb::Mesh* out);
// Every motion, hand map and collider (meshes inline).
void TakeToProto(const Take& take, pb::Take* out);

// --- message → core (the server) ---
struct TakeLimits {
  int max_frames = 200000;  // per motion (and track)
  int max_joints = 1024;    // per skeleton
  int max_motions = 16;
  int max_colliders = 64;
  int max_mesh_vertices = 2000000;  // per inline mesh
  int max_mesh_faces = 4000000;
};

struct TakeFromProtoOptions {
  TakeLimits limits;
  GeometryOptions geometry;  // search structures built for inline meshes
  // Builds an inline mesh's geometry (the server's content cache); default: MeshGeometry::Build
  // with `geometry`.
  std::function<absl::StatusOr<std::shared_ptr<const MeshGeometry>>(TriangleMesh)> build_mesh;
  // Resolves ColliderSpec.catalog_class (NotFound / FailedPrecondition when unknown). Optional:
  // without it a catalog class is a FailedPrecondition.
  std::function<absl::StatusOr<std::shared_ptr<const MeshGeometry>>(const std::string&)> catalog;
};

absl::StatusOr<Iso3> TransformFromProto(const pb::Transform& t, const std::string& field);
// A motion's channel values (frames × skeleton.num_channels(), row-major) into *out, resized to
// that shape once the count is right: InvalidArgument for another count, or naming the frame,
// channel and joint of a value that is not finite.
absl::Status ChannelsFromProto(const google::protobuf::RepeatedField<double>& values, int frames,
                               const Skeleton& skeleton, const std::string& field,
                               Motion::ChannelMatrix* out);
// Joints: unique non-empty names, parents before children, at most 6 distinct channels, finite
// offsets; at most limits.max_joints.
absl::StatusOr<Skeleton> SkeletonFromProto(const pb::Skeleton& sk, const std::string& field,
                                           const TakeLimits& limits);
absl::StatusOr<Motion> MotionFromProto(const pb::Motion& m, const std::string& field,
                                       const TakeLimits& limits);
absl::StatusOr<TriangleMesh> MeshFromProto(const pb::Mesh& m, const std::string& field,
                                           const TakeLimits& limits);
// A collider's inline mesh is then finalized as a loaded mesh file is (core/mesh.h FinalizeMesh
// with MeshLoadOptions' degenerate_area_m2: faces of no area dropped; none left is an error naming
// "take.colliders[i].mesh") before its geometry is built.
absl::StatusOr<Take> TakeFromProto(const pb::Take& msg, const TakeFromProtoOptions& options);

// A wrist trajectory of QueryNearestSegments (positions 3 per frame, unit quaternions 4 per frame).
void TrajectoryToProto(const WristTrajectory& t, pb::WristTrajectory* out);
absl::StatusOr<WristTrajectory> TrajectoryFromProto(const pb::WristTrajectory& t,
                                                    const std::string& field, int max_frames);

// Synthesis options ↔ SynthesisOptions message, row by row of synth/option_table.h (reflection on
// the message's field of the row's name; tests/proto/options_convert_test.cc checks every row has a
// field of its type and every field a row). ToProto sets the fields whose value differs from `base`
// (all of them when base is null); FromProto sets, on top of *options, the fields the message has,
// then validates the result (InvalidArgument naming "options.<field>").
void SynthesisOptionsToProto(const synth::SynthesisOptions& options,
                             const synth::SynthesisOptions* base, pb::SynthesisOptions* out);
absl::Status SynthesisOptionsFromProto(const pb::SynthesisOptions& msg,
                                       synth::SynthesisOptions* options);

// Side names of the protocol: "left" / "right" (core's SideName the other way).
absl::StatusOr<Side> SideFromProto(const std::string& side, const std::string& field);

}  // namespace fingersynth::proto
