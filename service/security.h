// How the server meets the network (issue 18): exactly one listening socket, TLS and mutual TLS,
// an optional bearer token, and what it tells about its host. Kept apart from the handlers so
// that the tests and main.cc build the same credentials.
//
// - Listening: gRPC binds every address a host name resolves to (localhost → 127.0.0.1 and ::1,
//   each its own ephemeral port with port 0, of which only one is reported). SingleListenAddress
//   resolves the name first and keeps one numeric address, so the server has exactly the socket
//   it reports. "unix:PATH" passes through.
// - TLS: ServerTls (certificate chain and key, PEM; with a client CA, clients must present a
//   certificate it signed: mutual TLS). Without it the server listens in plaintext (for a
//   loopback address or behind a TLS-terminating proxy; docs/deployment.md).
// - Token: with a token (from a file, or the environment variable FINGERSYNTH_SERVER_TOKEN),
//   every call of the FingerSynthesis service must carry "authorization: Bearer <token>"
//   (compared in constant time) or is UNAUTHENTICATED. The standard health service answers
//   without it (load balancers and probes cannot send one; it says only SERVING or not), and
//   reflection, which cannot check it, is refused together with a token.
#pragma once

#include <grpcpp/grpcpp.h>

#include <memory>
#include <optional>
#include <string>

#include "absl/status/statusor.h"

namespace fingersynth::service {

// "HOST:PORT", "[V6]:PORT" or "unix:PATH" → one numeric address of HOST (the first getaddrinfo
// gives for a name), or an error naming the address.
absl::StatusOr<std::string> SingleListenAddress(const std::string& listen);

struct ServerTls {
  std::string cert_file;       // PEM certificate chain
  std::string key_file;        // PEM private key
  std::string client_ca_file;  // PEM: clients must present a certificate signed by it (mTLS)
  bool enabled() const { return !cert_file.empty() || !key_file.empty(); }
};

// The credentials for `tls` (insecure when not enabled); errors name the file that is missing,
// unreadable or not PEM.
absl::StatusOr<std::shared_ptr<grpc::ServerCredentials>> MakeServerCredentials(
    const ServerTls& tls);

// The token from `file` (trailing whitespace removed), else from the environment variable
// FINGERSYNTH_SERVER_TOKEN, else none. An empty token, or one with characters outside printable
// ASCII, is an error.
inline constexpr const char* kServerTokenEnv = "FINGERSYNTH_SERVER_TOKEN";
absl::StatusOr<std::optional<std::string>> LoadServerToken(const std::string& file);

// Constant-time check of a call's "authorization" metadata against "Bearer <token>".
bool BearerMatches(const grpc::ServerContext& context, const std::string& token);

// Constant-time comparison of two strings (the time depends on their lengths only).
bool ConstantTimeEquals(const std::string& a, const std::string& b);

// A log field: control characters, backslashes and bytes that are not UTF-8 escaped (\n, \xNN), at
// most `max_bytes` of the input kept ("…(+N bytes)" after), so that a request cannot forge or flood
// log lines.
std::string LogField(std::string_view s, size_t max_bytes = 512);

}  // namespace fingersynth::service
