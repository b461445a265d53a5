#include "clients/cpp/client.h"

#include <cctype>
#include <cstdlib>
#include <thread>

#include "absl/strings/str_cat.h"
#include "core/file_io.h"
#include "grpc/health/v1/health.grpc.pb.h"

namespace fingersynth::client {
namespace {

// absl::Status → grpc::Status (the codes are the same).
grpc::Status ToGrpc(const absl::Status& s) {
  if (s.ok()) return grpc::Status::OK;
  return grpc::Status(static_cast<grpc::StatusCode>(s.code()), std::string(s.message()));
}

// A certificate, key or token file of at most 1 MiB (core/file_io.h: regular files only).
absl::StatusOr<std::string> ReadSmallFile(const char* variable, const std::string& path) {
  return WithContext(ReadTextFile(path, size_t{1} << 20), variable);
}

}  // namespace

absl::StatusOr<ClientOptions> ClientOptionsFromEnvironment(ClientOptions base) {
  auto env = [](const char* name) {
    const char* v = std::getenv(name);
    return std::string(v == nullptr ? "" : v);
  };
  const std::string ca = env("FINGERSYNTH_TLS_CA"), cert = env("FINGERSYNTH_TLS_CERT"),
                    key = env("FINGERSYNTH_TLS_KEY"), name = env("FINGERSYNTH_TLS_SERVER_NAME");
  if (!ca.empty() || !cert.empty() || !key.empty() || !name.empty()) base.tls = true;
  if (cert.empty() != key.empty()) {
    return absl::InvalidArgumentError(
        "FINGERSYNTH_TLS_CERT and FINGERSYNTH_TLS_KEY go together (mutual TLS)");
  }
  if (!ca.empty()) {
    FS_ASSIGN_OR_RETURN(base.tls_root_pem, ReadSmallFile("FINGERSYNTH_TLS_CA", ca));
  }
  if (!cert.empty()) {
    FS_ASSIGN_OR_RETURN(base.tls_cert_pem, ReadSmallFile("FINGERSYNTH_TLS_CERT", cert));
    FS_ASSIGN_OR_RETURN(base.tls_key_pem, ReadSmallFile("FINGERSYNTH_TLS_KEY", key));
  }
  if (!name.empty()) base.tls_server_name = name;
  std::string token = env("FINGERSYNTH_TOKEN");
  if (const std::string file = env("FINGERSYNTH_TOKEN_FILE"); token.empty() && !file.empty()) {
    FS_ASSIGN_OR_RETURN(token, ReadSmallFile("FINGERSYNTH_TOKEN_FILE", file));
  }
  while (!token.empty() && std::isspace(static_cast<unsigned char>(token.back()))) token.pop_back();
  if (!token.empty()) base.token = token;
  return base;
}

std::string ChannelTarget(const std::string& target) {
  if (target.find(',') == std::string::npos) return target;
  // An address list: gRPC's ipv4 (or ipv6) resolver takes them comma-separated.
  return target.rfind("ipv4:", 0) == 0 || target.rfind("ipv6:", 0) == 0 ? target : "ipv4:" + target;
}

Client::Client(const std::string& target, ClientOptions options) : options_(options) {
  grpc::ChannelArguments args;
  args.SetMaxReceiveMessageSize(options_.max_receive_bytes);
  args.SetMaxSendMessageSize(options_.max_send_bytes);
  // Takes are megabytes: let HTTP/2 flow control open the window wide at once, not grow it.
  args.SetInt("grpc.http2.lookahead_bytes", 16 << 20);
  args.SetInt("grpc.http2.max_frame_size", 4 << 20);
  // round_robin over every resolved address, skipping replicas whose health check fails.
  if (options_.health_checked) {
    args.SetServiceConfigJSON(
        R"({"loadBalancingConfig": [{"round_robin": {}}], "healthCheckConfig": {"serviceName": ""}})");
  }
  std::shared_ptr<grpc::ChannelCredentials> credentials = grpc::InsecureChannelCredentials();
  if (options_.tls) {
    grpc::SslCredentialsOptions ssl;
    ssl.pem_root_certs = options_.tls_root_pem;
    ssl.pem_cert_chain = options_.tls_cert_pem;
    ssl.pem_private_key = options_.tls_key_pem;
    credentials = grpc::SslCredentials(ssl);
    if (!options_.tls_server_name.empty()) {
      args.SetSslTargetNameOverride(options_.tls_server_name);
    }
  }
  channel_ = grpc::CreateCustomChannel(ChannelTarget(target), credentials, args);
  stub_ = pb::FingerSynthesis::NewStub(channel_);
}

void Client::Prepare(grpc::ClientContext* context, std::optional<double> deadline_s) const {
  if (!options_.token.empty()) context->AddMetadata("authorization", "Bearer " + options_.token);
  const double d = deadline_s.value_or(options_.deadline_s);
  if (d > 0) {
    context->set_deadline(std::chrono::system_clock::now() +
                          std::chrono::microseconds(static_cast<int64_t>(d * 1e6)));
  }
}

grpc::Status Client::Health(std::string* status_name) {
  auto stub = grpc::health::v1::Health::NewStub(channel_);
  grpc::ClientContext context;
  Prepare(&context, 10.0);
  grpc::health::v1::HealthCheckRequest request;
  grpc::health::v1::HealthCheckResponse response;
  grpc::Status s = stub->Check(&context, request, &response);
  if (!s.ok()) return s;
  const std::string name =
      grpc::health::v1::HealthCheckResponse::ServingStatus_Name(response.status());
  if (status_name) *status_name = name;
  if (response.status() != grpc::health::v1::HealthCheckResponse::SERVING) {
    return grpc::Status(grpc::StatusCode::UNAVAILABLE, "server is " + name);
  }
  return grpc::Status::OK;
}

bool Client::WaitUntilServing(double timeout_s) {
  const auto end = std::chrono::steady_clock::now() +
                   std::chrono::microseconds(static_cast<int64_t>(timeout_s * 1e6));
  while (std::chrono::steady_clock::now() < end) {
    if (Health().ok()) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  return false;
}

grpc::Status Client::Info(pb::DatabaseInfo* out) {
  grpc::ClientContext context;
  Prepare(&context, 30.0);
  return stub_->GetDatabaseInfo(&context, pb::GetDatabaseInfoRequest(), out);
}

grpc::Status Client::Query(const pb::QueryNearestSegmentsRequest& request,
                           pb::QueryNearestSegmentsResponse* out) {
  grpc::ClientContext context;
  Prepare(&context, std::nullopt);
  return stub_->QueryNearestSegments(&context, request, out);
}

grpc::Status Client::FindHands(const pb::FindHandsRequest& request, pb::FindHandsResponse* out) {
  grpc::ClientContext context;
  Prepare(&context, std::nullopt);
  return stub_->FindHands(&context, request, out);
}

grpc::Status Client::Synthesize(const pb::SynthesizeRequest& request, pb::SynthesizeResponse* out,
                                std::optional<double> deadline_s) {
  grpc::ClientContext context;
  Prepare(&context, deadline_s);
  return stub_->Synthesize(&context, request, out);
}

grpc::Status Client::SynthesizeStream(
    const pb::SynthesizeRequest& request, pb::SynthesizeResponse* out,
    const std::function<void(const std::string&, double)>& progress,
    std::optional<double> deadline_s) {
  grpc::ClientContext context;
  Prepare(&context, deadline_s);
  auto reader = stub_->SynthesizeStream(&context, request);
  pb::SynthesizeStreamMessage msg;
  proto::ResultAssembler result;
  while (reader->Read(&msg)) {
    absl::Status s;
    if (msg.has_progress()) {
      auto p = proto::ProgressFromProto(msg.progress());
      if (p.ok() && progress) progress(p->stage, p->fraction);
      s = p.status();
    } else if (msg.has_chunk()) {
      s = result.Add(msg.chunk());
    }
    if (!s.ok()) {
      context.TryCancel();
      return ToGrpc(s);
    }
  }
  grpc::Status s = reader->Finish();
  if (!s.ok()) return s;
  return ToGrpc(result.Finish(out));
}

absl::StatusOr<std::vector<Motion>> OutputMotions(const Take& take,
                                                  const pb::SynthesizeResponse& response) {
  std::vector<Motion> motions;
  std::vector<std::string> bvh;
  FS_RETURN_IF_ERROR(proto::OutputMotionsFromProto(
      response, take, {.tracks = false, .channels = true, .bvh = false}, &motions, &bvh));
  return motions;
}

}  // namespace fingersynth::client
