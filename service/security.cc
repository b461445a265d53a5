#include "service/security.h"

#include <arpa/inet.h>
#include <netdb.h>
#include <sys/socket.h>

#include <cstdlib>

#include "absl/strings/str_cat.h"
#include "core/file_io.h"
#include "core/status.h"

namespace fingersynth::service {
namespace {

absl::StatusOr<std::string> ReadPem(const std::string& path, const char* what) {
  FS_ASSIGN_OR_RETURN(std::string text, WithContext(ReadTextFile(path, size_t{1} << 20), what));
  if (text.find("-----BEGIN ") == std::string::npos) {
    return absl::InvalidArgumentError(absl::StrCat(what, " ", path, ": not PEM"));
  }
  return text;
}

// The length of the valid UTF-8 multi-byte sequence starting at s[i] (2–4), else 0.
size_t Utf8Length(std::string_view s, size_t i) {
  const unsigned char c = static_cast<unsigned char>(s[i]);
  const size_t len = c >= 0xc2 && c <= 0xdf   ? 2
                     : c >= 0xe0 && c <= 0xef ? 3
                     : c >= 0xf0 && c <= 0xf4 ? 4
                                              : 0;
  if (len == 0 || i + len > s.size()) return 0;
  for (size_t k = 1; k < len; ++k) {
    if ((static_cast<unsigned char>(s[i + k]) & 0xc0) != 0x80) return 0;
  }
  return len;
}

}  // namespace

absl::StatusOr<std::string> SingleListenAddress(const std::string& listen) {
  if (listen.rfind("unix:", 0) == 0) return listen;
  const size_t colon = listen.rfind(':');
  if (colon == std::string::npos || colon + 1 == listen.size()) {
    return absl::InvalidArgumentError(
        absl::StrCat("--listen ", listen, ": expected HOST:PORT, [IPV6]:PORT or unix:PATH"));
  }
  std::string host = listen.substr(0, colon);
  const std::string port = listen.substr(colon + 1);
  for (char c : port) {
    if (c < '0' || c > '9') {
      return absl::InvalidArgumentError(absl::StrCat("--listen ", listen, ": bad port"));
    }
  }
  if (host.size() >= 2 && host.front() == '[' && host.back() == ']') {
    host = host.substr(1, host.size() - 2);
  }
  if (host.empty()) {
    return absl::InvalidArgumentError(
        absl::StrCat("--listen ", listen, ": give a host (0.0.0.0 or [::] for every interface)"));
  }
  addrinfo hints{};
  hints.ai_family = AF_UNSPEC;
  hints.ai_socktype = SOCK_STREAM;
  addrinfo* found = nullptr;
  if (const int err = getaddrinfo(host.c_str(), port.c_str(), &hints, &found); err != 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("--listen ", listen, ": cannot resolve ", host, ": ", gai_strerror(err)));
  }
  char text[INET6_ADDRSTRLEN] = {0};
  const addrinfo& a = *found;
  const bool v6 = a.ai_family == AF_INET6;
  const void* addr =
      v6 ? static_cast<const void*>(&reinterpret_cast<sockaddr_in6*>(a.ai_addr)->sin6_addr)
         : static_cast<const void*>(&reinterpret_cast<sockaddr_in*>(a.ai_addr)->sin_addr);
  const bool ok = inet_ntop(a.ai_family, addr, text, sizeof text) != nullptr;
  freeaddrinfo(found);
  if (!ok) return absl::InvalidArgumentError(absl::StrCat("--listen ", listen, ": bad address"));
  return v6 ? absl::StrCat("[", text, "]:", port) : absl::StrCat(text, ":", port);
}

absl::StatusOr<std::shared_ptr<grpc::ServerCredentials>> MakeServerCredentials(
    const ServerTls& tls) {
  if (!tls.enabled()) {
    if (!tls.client_ca_file.empty()) {
      return absl::InvalidArgumentError("--tls-client-ca needs --tls-cert and --tls-key");
    }
    return grpc::InsecureServerCredentials();
  }
  if (tls.cert_file.empty() || tls.key_file.empty()) {
    return absl::InvalidArgumentError("TLS needs both --tls-cert and --tls-key");
  }
  grpc::SslServerCredentialsOptions o(GRPC_SSL_DONT_REQUEST_CLIENT_CERTIFICATE);
  grpc::SslServerCredentialsOptions::PemKeyCertPair pair;
  FS_ASSIGN_OR_RETURN(pair.cert_chain, ReadPem(tls.cert_file, "--tls-cert"));
  FS_ASSIGN_OR_RETURN(pair.private_key, ReadPem(tls.key_file, "--tls-key"));
  o.pem_key_cert_pairs.push_back(pair);
  if (!tls.client_ca_file.empty()) {
    FS_ASSIGN_OR_RETURN(o.pem_root_certs, ReadPem(tls.client_ca_file, "--tls-client-ca"));
    o.client_certificate_request = GRPC_SSL_REQUEST_AND_REQUIRE_CLIENT_CERTIFICATE_AND_VERIFY;
  }
  return grpc::SslServerCredentials(o);
}

absl::StatusOr<std::optional<std::string>> LoadServerToken(const std::string& file) {
  std::string token;
  std::string from;
  if (!file.empty()) {
    FS_ASSIGN_OR_RETURN(token, WithContext(ReadTextFile(file, 4096), "--token-file"));
    from = "--token-file " + file;
  } else if (const char* env = std::getenv(kServerTokenEnv); env != nullptr) {
    token = env;
    from = kServerTokenEnv;
  } else {
    return std::optional<std::string>();
  }
  while (!token.empty() && (token.back() == '\n' || token.back() == '\r' || token.back() == ' ' ||
                            token.back() == '\t')) {
    token.pop_back();
  }
  if (token.empty()) return absl::InvalidArgumentError(from + ": the token is empty");
  for (unsigned char c : token) {
    if (c < 0x21 || c > 0x7e) {
      return absl::InvalidArgumentError(
          from + ": the token must be printable ASCII without spaces (it travels in a header)");
    }
  }
  return std::optional<std::string>(token);
}

bool ConstantTimeEquals(const std::string& a, const std::string& b) {
  // Every byte of the longer string is visited; the lengths enter the result, not the timing
  // of the comparison's content.
  const size_t n = std::max(a.size(), b.size());
  unsigned char diff = a.size() == b.size() ? 0 : 1;
  for (size_t i = 0; i < n; ++i) {
    const unsigned char x = i < a.size() ? static_cast<unsigned char>(a[i]) : 0;
    const unsigned char y = i < b.size() ? static_cast<unsigned char>(b[i]) : 0;
    diff |= x ^ y;
  }
  return diff == 0;
}

bool BearerMatches(const grpc::ServerContext& context, const std::string& token) {
  const auto& md = context.client_metadata();
  const auto range = md.equal_range("authorization");
  bool ok = false;
  int count = 0;
  for (auto it = range.first; it != range.second; ++it) {
    ++count;
    ok = ConstantTimeEquals(std::string(it->second.data(), it->second.size()), "Bearer " + token);
  }
  return count == 1 && ok;
}

std::string LogField(std::string_view s, size_t max_bytes) {
  std::string out;
  const size_t n = std::min(s.size(), max_bytes);
  out.reserve(n + 16);
  static const char* hex = "0123456789abcdef";
  for (size_t i = 0; i < n; ++i) {
    const unsigned char c = static_cast<unsigned char>(s[i]);
    if (c == '\n') {
      out += "\\n";
    } else if (c == '\r') {
      out += "\\r";
    } else if (c == '\t') {
      out += "\\t";
    } else if (c == '\\') {
      out += "\\\\";
    } else if (c >= 0x80 && Utf8Length(s, i) > 0 && i + Utf8Length(s, i) <= n) {
      const size_t len = Utf8Length(s, i);  // a valid multi-byte character is kept as it is
      out.append(s.data() + i, len);
      i += len - 1;
    } else if (c < 0x20 || c >= 0x7f) {
      out += "\\x";
      out += hex[c >> 4];
      out += hex[c & 15];
    } else {
      out += static_cast<char>(c);
    }
  }
  if (s.size() > n) absl::StrAppend(&out, "…(+", s.size() - n, " bytes)");
  return out;
}

}  // namespace fingersynth::service
