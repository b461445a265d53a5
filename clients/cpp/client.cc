#include "clients/cpp/client.h"

#include <thread>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "grpc/health/v1/health.grpc.pb.h"

namespace fingersynth::client {

std::string ChannelTarget(const std::string& target) {
  if (target.find(',') == std::string::npos) return target;
  // An address list: gRPC's ipv4 (or ipv6) resolver takes them comma-separated.
  return target.rfind("ipv4:", 0) == 0 || target.rfind("ipv6:", 0) == 0 ? target : "ipv4:" + target;
}

Client::Client(const std::string& target, ClientOptions options) : options_(options) {
  grpc::ChannelArguments args;
  args.SetMaxReceiveMessageSize(options_.max_receive_bytes);
  args.SetMaxSendMessageSize(options_.max_send_bytes);
  // Takes are megabytes: let HTTP/2 flow control open the window wide at once instead of growing it.
  args.SetInt("grpc.http2.lookahead_bytes", 16 << 20);
  args.SetInt("grpc.http2.max_frame_size", 4 << 20);
  // round_robin over every resolved address, skipping replicas whose health check fails.
  if (options_.health_checked) {
    args.SetServiceConfigJSON(
        R"({"loadBalancingConfig": [{"round_robin": {}}], "healthCheckConfig": {"serviceName": ""}})");
  }
  channel_ = grpc::CreateCustomChannel(ChannelTarget(target), grpc::InsecureChannelCredentials(), args);
  stub_ = pb::FingerSynthesis::NewStub(channel_);
}

void Client::SetDeadline(grpc::ClientContext* context, std::optional<double> deadline_s) const {
  const double d = deadline_s.value_or(options_.deadline_s);
  if (d > 0) {
    context->set_deadline(std::chrono::system_clock::now() +
                          std::chrono::microseconds(static_cast<int64_t>(d * 1e6)));
  }
}

grpc::Status Client::Health(std::string* status_name) {
  auto stub = grpc::health::v1::Health::NewStub(channel_);
  grpc::ClientContext context;
  SetDeadline(&context, 10.0);
  grpc::health::v1::HealthCheckRequest request;
  grpc::health::v1::HealthCheckResponse response;
  grpc::Status s = stub->Check(&context, request, &response);
  if (!s.ok()) return s;
  const std::string name = grpc::health::v1::HealthCheckResponse::ServingStatus_Name(response.status());
  if (status_name) *status_name = name;
  if (response.status() != grpc::health::v1::HealthCheckResponse::SERVING) {
    return grpc::Status(grpc::StatusCode::UNAVAILABLE, "server is " + name);
  }
  return grpc::Status::OK;
}

bool Client::WaitUntilServing(double timeout_s) {
  const auto end = std::chrono::steady_clock::now() + std::chrono::microseconds(static_cast<int64_t>(timeout_s * 1e6));
  while (std::chrono::steady_clock::now() < end) {
    if (Health().ok()) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  return false;
}

grpc::Status Client::Info(pb::DatabaseInfo* out) {
  grpc::ClientContext context;
  SetDeadline(&context, 30.0);
  return stub_->GetDatabaseInfo(&context, pb::GetDatabaseInfoRequest(), out);
}

grpc::Status Client::Query(const pb::QueryNearestSegmentsRequest& request, pb::QueryNearestSegmentsResponse* out) {
  grpc::ClientContext context;
  SetDeadline(&context, std::nullopt);
  return stub_->QueryNearestSegments(&context, request, out);
}

grpc::Status Client::Synthesize(const pb::SynthesizeRequest& request, pb::SynthesizeResponse* out,
                                std::optional<double> deadline_s) {
  grpc::ClientContext context;
  SetDeadline(&context, deadline_s);
  return stub_->Synthesize(&context, request, out);
}

grpc::Status Client::SynthesizeStream(const pb::SynthesizeRequest& request, pb::SynthesizeResponse* out,
                                      const std::function<void(const std::string&, double)>& progress,
                                      std::optional<double> deadline_s) {
  grpc::ClientContext context;
  SetDeadline(&context, deadline_s);
  auto reader = stub_->SynthesizeStream(&context, request);
  pb::SynthesizeStreamMessage msg;
  std::string data;
  int expected = -1, next = 0;
  while (reader->Read(&msg)) {
    if (msg.has_progress()) {
      if (progress) progress(msg.progress().stage(), msg.progress().fraction());
    } else if (msg.has_chunk()) {
      if (msg.chunk().index() != next) {
        context.TryCancel();
        return grpc::Status(grpc::StatusCode::DATA_LOSS, absl::StrCat("chunk ", msg.chunk().index(), " arrived, expected ", next));
      }
      expected = msg.chunk().count();
      data += msg.chunk().data();
      ++next;
    }
  }
  grpc::Status s = reader->Finish();
  if (!s.ok()) return s;
  if (expected < 0 || next != expected) {
    return grpc::Status(grpc::StatusCode::DATA_LOSS, absl::StrCat("received ", next, " of ", expected, " chunks"));
  }
  if (!out->ParseFromString(data)) return grpc::Status(grpc::StatusCode::DATA_LOSS, "result does not parse");
  return grpc::Status::OK;
}

absl::StatusOr<std::vector<Motion>> OutputMotions(const Take& take, const pb::SynthesizeResponse& response) {
  std::vector<Motion> out;
  for (const TakeMotion& tm : take.motions) out.push_back(*tm.motion);
  for (const pb::OutputMotion& om : response.motions()) {
    int i = -1;
    for (size_t k = 0; k < take.motions.size(); ++k) {
      if (take.motions[k].id == om.id()) i = static_cast<int>(k);
    }
    if (i < 0) return absl::InvalidArgumentError("response motion '" + om.id() + "' is not in the take");
    Motion::ChannelMatrix& ch = out[i].mutable_channels();
    if (om.channels_size() != ch.size()) {
      return absl::InvalidArgumentError(absl::StrCat("response motion '", om.id(), "' has ", om.channels_size(),
                                                     " values, the take's has ", ch.size()));
    }
    std::copy(om.channels().begin(), om.channels().end(), ch.data());
  }
  return out;
}

}  // namespace fingersynth::client
