// C++ client of fingersynth-server: a channel over one or more addresses and typed calls. The
// calls take and give the protocol's messages; proto/convert_rpc.h converts them from and to engine
// types (SynthesizeRequestToProto, SynthesizeResponseFromProto, SegmentQueryToProto,
// SearchResultFromProto, DatabaseInfoFromProto) and checks what the server sent.
//
// Targets: "HOST:PORT"; several comma-separated "HOST:PORT,HOST:PORT" (stateless replicas that all
// load the same database file) or "dns:///name:port" use gRPC's own round_robin policy with
// client-side health checking (grpc.health.v1): a replica that says NOT_SERVING (loading, draining)
// gets no new calls.
#pragma once

#include <grpcpp/grpcpp.h>

#include <chrono>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "core/take.h"
#include "fingersynth/v1/fingersynth.grpc.pb.h"
#include "proto/convert_rpc.h"

namespace fingersynth::client {

namespace pb = ::fingersynth::v1;

struct ClientOptions {
  // Per-call deadline (seconds); 0 = none.
  double deadline_s = 600;
  // Largest response accepted (bytes); synthesis of a long take returns every channel.
  int max_receive_bytes = 1 << 30;
  int max_send_bytes = 1 << 30;
  // round_robin with client-side health checking (above). false: one plain connection that sends
  // every call whatever the server's health says, to see what a loading or draining server answers
  // itself (`fingersynth health`, tests).
  bool health_checked = true;
  // TLS (docs/deployment.md): with tls, the server's certificate must be signed by tls_root_pem
  // (PEM text; empty: the system's roots); with a certificate chain and key the client presents
  // them (mutual TLS). tls_server_name overrides the name checked in the server's certificate.
  bool tls = false;
  std::string tls_root_pem, tls_cert_pem, tls_key_pem, tls_server_name;
  // Sent as "authorization: Bearer <token>" with every call (empty: none).
  std::string token;
};

// `base` with the TLS files and the token the environment names, for command-line tools:
// FINGERSYNTH_TLS_CA (the CA file; setting any FINGERSYNTH_TLS_* turns TLS on),
// FINGERSYNTH_TLS_CERT and FINGERSYNTH_TLS_KEY (the client's certificate and key, mutual TLS),
// FINGERSYNTH_TLS_SERVER_NAME, FINGERSYNTH_TOKEN or FINGERSYNTH_TOKEN_FILE. Errors name the
// variable and the file.
absl::StatusOr<ClientOptions> ClientOptionsFromEnvironment(ClientOptions base = {});

// The channel target gRPC is given for `target` (see above): "ipv4:a,b" for an address list.
std::string ChannelTarget(const std::string& target);

class Client {
 public:
  Client(const std::string& target, ClientOptions options = {});

  // grpc.health.v1 Check of the whole server ("" service): SERVING → OK, else UNAVAILABLE.
  grpc::Status Health(std::string* status_name = nullptr);
  // Waits until the channel is connected and a health check says SERVING, or the timeout.
  bool WaitUntilServing(double timeout_s);
  grpc::Status Info(pb::DatabaseInfo* out);
  grpc::Status Query(const pb::QueryNearestSegmentsRequest& request,
                     pb::QueryNearestSegmentsResponse* out);
  grpc::Status FindHands(const pb::FindHandsRequest& request, pb::FindHandsResponse* out);
  grpc::Status Synthesize(const pb::SynthesizeRequest& request, pb::SynthesizeResponse* out,
                          std::optional<double> deadline_s = std::nullopt);
  // Streaming: progress(stage, fraction) per progress message; chunks reassembled into `out`
  // (proto::ResultAssembler). DATA_LOSS for chunks lost, reordered or unparsable, INVALID_ARGUMENT
  // for a malformed progress message (proto::ProgressFromProto); the call is then cancelled.
  grpc::Status SynthesizeStream(
      const pb::SynthesizeRequest& request, pb::SynthesizeResponse* out,
      const std::function<void(const std::string&, double)>& progress = {},
      std::optional<double> deadline_s = std::nullopt);

  const std::shared_ptr<grpc::Channel>& channel() const { return channel_; }

 private:
  // The call's deadline and its token.
  void Prepare(grpc::ClientContext* context, std::optional<double> deadline_s) const;
  ClientOptions options_;
  std::shared_ptr<grpc::Channel> channel_;
  std::unique_ptr<pb::FingerSynthesis::Stub> stub_;
};

// The motions of `take` with the response's channels written (the synthesized output, as the
// in-process engine returns it): proto::OutputMotionsFromProto for a response with channels.
// InvalidArgument, naming the field, when the response does not fit the take.
absl::StatusOr<std::vector<Motion>> OutputMotions(const Take& take,
                                                  const pb::SynthesizeResponse& response);

}  // namespace fingersynth::client
