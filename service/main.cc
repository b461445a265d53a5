// fingersynth-server: serves one database over gRPC (service/README.md).
//
//   fingersynth-server --db db.h5 --listen 127.0.0.1:50051 [--threads N] [--max-frames N] ...
//
// Starts listening at once (grpc.health.v1 says NOT_SERVING and every call is UNAVAILABLE), loads
// and verifies the database, then reports SERVING. It prints "listening on HOST:PORT" on stdout
// when the port is bound (with port 0 the kernel picks one: tests read it from there or from
// --port-file). SIGTERM / SIGINT: health NOT_SERVING, new calls UNAVAILABLE, in-flight calls drain
// for up to --grace-s seconds (then --drain-linger-s for their answers to reach the clients), exit
// 0. Network and security options (--tls-*, --token-file, --reflection, --expose-host-details):
// service/security.h and docs/deployment.md.
#include <grpcpp/ext/proto_server_reflection_plugin.h>
#include <grpcpp/grpcpp.h>
#include <grpcpp/health_check_service_interface.h>
#include <signal.h>
#include <unistd.h>

#include <CLI/CLI.hpp>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <random>
#include <thread>

#include "absl/strings/str_cat.h"
#include "core/exit_codes.h"
#include "core/file_io.h"
#include "core/version.h"
#include "service/allocator.h"
#include "service/security.h"
#include "service/service.h"

namespace fs = fingersynth;

int main(int argc, char** argv) {
  CLI::App app{"fingersynth-server: finger motion synthesis over gRPC"};
  app.set_version_flag("--version", fingersynth::VersionLine("fingersynth-server"));
  std::string db_path, listen = "127.0.0.1:50051", port_file;
  int threads = 0;
  double grace_s = 10.0;
  double linger_s = 2.0;
  fs::service::ServiceOptions o;
  app.add_option("--db", db_path, "Database file (fingersynth-ingest build)")->required();
  app.add_option("--listen", listen, "Address to listen on (port 0: any free port)")
      ->capture_default_str();
  app.add_option("--port-file", port_file, "Write the bound port here once listening");
  app.add_option("--threads", threads, "Polling threads of the server (0 = number of cores)")
      ->capture_default_str();
  app.add_option("--max-frames", o.max_frames, "Frames per motion of a request")
      ->capture_default_str();
  app.add_option("--max-channels", o.max_channels, "Channel values per frame of a request")
      ->capture_default_str();
  app.add_option("--max-work", o.max_work, "Per-request budget: frames × hands × colliders")
      ->capture_default_str();
  app.add_option("--max-in-flight", o.max_in_flight, "Concurrent synthesis calls")
      ->capture_default_str();
  app.add_option("--max-call-s", o.max_call_s,
                 "Longest a synthesis call may run, whatever its deadline (s; 0: no limit)")
      ->capture_default_str();
  app.add_option("--max-mesh-vertices", o.max_mesh_vertices, "Vertices per inline mesh")
      ->capture_default_str();
  app.add_option("--max-mesh-faces", o.max_mesh_faces, "Triangles per inline mesh")
      ->capture_default_str();
  app.add_option("--mesh-cache-entries", o.mesh_cache_entries,
                 "Request meshes kept built between calls (by content)")
      ->capture_default_str();
  app.add_option("--mesh-cache-mib", o.mesh_cache_mib,
                 "…and the memory they may hold (MiB; a larger mesh is not kept)")
      ->capture_default_str();
  app.add_option("--max-queries-in-flight", o.max_queries_in_flight,
                 "Concurrent QueryNearestSegments calls")
      ->capture_default_str();
  app.add_option("--max-query-matches", o.max_query_matches,
                 "Matches one QueryNearestSegments call may ask for (queries × k)")
      ->capture_default_str();
  app.add_option("--grid-cell-mm", o.grid_cell_m, "Distance-grid cell of request meshes (mm)")
      ->capture_default_str()
      ->transform([](std::string s) { return std::to_string(std::stod(s) * 1e-3); });
  app.add_option(
      "--catalog-root", o.catalog_root,
      "Folder the database's class meshes are named relative to (enables catalog_class)");
  app.add_option("--grace-s", grace_s, "Drain time for in-flight calls on SIGTERM")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  app.add_option("--drain-linger-s", linger_s,
                 "On SIGTERM, time between the last synthesis call's end and closing the "
                 "connections (within --grace-s), for clients to read the rest of its answer")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  fs::service::ServerTls tls;
  app.add_option("--tls-cert", tls.cert_file, "TLS: the server's certificate chain (PEM)");
  app.add_option("--tls-key", tls.key_file, "TLS: the server's private key (PEM)");
  app.add_option("--tls-client-ca", tls.client_ca_file,
                 "Mutual TLS: clients must present a certificate signed by this CA (PEM)");
  std::string token_file;
  app.add_option("--token-file", token_file,
                 "Every call must carry this bearer token (default: the environment variable "
                 "FINGERSYNTH_SERVER_TOKEN when set; health checks answer without it)");
  bool reflection = false;
  app.add_flag("--reflection", reflection,
               "Serve gRPC reflection (the schema, for grpcurl; unauthenticated, so not with a "
               "token)");
  app.add_flag("--expose-host-details", o.expose_host_details,
               "GetDatabaseInfo tells the database's full path and the server's PID (default: the "
               "file name and a random instance id)");
  std::string unknown_classes = "query-time";
  app.add_option("--unknown-classes", unknown_classes,
                 "A collider class without variants in the database: corrected at query time, or "
                 "refused (FAILED_PRECONDITION)")
      ->capture_default_str()
      ->check(CLI::IsMember({"query-time", "refuse"}));
  double wait_db_s = 0;
  app.add_option("--wait-for-db-s", wait_db_s,
                 "When the database file does not exist yet (staged by another process), wait up "
                 "to this long for it (listening, NOT_SERVING) before loading it")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  fs::service::AllocatorOptions memory;
  app.add_option("--malloc-arenas", memory.arenas,
                 "malloc arenas for all threads (0 = glibc default)")
      ->capture_default_str();
  app.add_option("--retain-mib", memory.retain_mib,
                 "Freed memory kept for the next call instead of returned to the kernel (MiB; 0 = "
                 "glibc default)")
      ->capture_default_str();
  app.add_option("--mmap-threshold-mib", memory.mmap_threshold_mib,
                 "Allocations above this are fresh mmaps (MiB, at most 32; 0 = glibc default)")
      ->capture_default_str();
  app.add_option("--release-idle-s", memory.idle_release_s,
                 "Return freed memory to the kernel once no call has run for this long (s; 0 = "
                 "never)")
      ->capture_default_str();
  app.add_option("--release-growth-mib", memory.idle_release_growth_mib,
                 "While idle, return it again when malloc's free memory grew by this much (MiB)")
      ->capture_default_str();
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return fingersynth::UsageExit(app.exit(e));
  }
  // Signals are taken by a dedicated thread (sigwait): block them before gRPC starts its threads
  // (creating credentials already starts gRPC, and every thread inherits this mask).
  sigset_t signals;
  sigemptyset(&signals);
  sigaddset(&signals, SIGTERM);
  sigaddset(&signals, SIGINT);
  pthread_sigmask(SIG_BLOCK, &signals, nullptr);
  o.refuse_unknown_classes = unknown_classes == "refuse";
  auto usage_error = [](const absl::Status& s) {
    std::fprintf(stderr, "fingersynth-server: %s\n", std::string(s.message()).c_str());
    return 2;
  };
  for (const absl::Status& s : {o.Validate(), fs::service::ConfigureAllocator(memory)}) {
    if (!s.ok()) return usage_error(s);
  }
  auto address = fs::service::SingleListenAddress(listen);
  if (!address.ok()) return usage_error(address.status());
  auto credentials = fs::service::MakeServerCredentials(tls);
  if (!credentials.ok()) return usage_error(credentials.status());
  auto token = fs::service::LoadServerToken(token_file);
  if (!token.ok()) return usage_error(token.status());
  o.token = *token;
  if (reflection && o.token) {
    return usage_error(absl::InvalidArgumentError(
        "--reflection cannot be combined with a token: gRPC's reflection service does not check "
        "it"));
  }

  grpc::EnableDefaultHealthCheckService(true);
  if (reflection) grpc::reflection::InitProtoReflectionServerBuilderPlugin();
  fs::service::FingerSynthesisService service(o);
  grpc::ServerBuilder builder;
  int port = 0;
  // One numeric address, so exactly one socket (service/security.h SingleListenAddress).
  builder.AddListeningPort(*address, *credentials, &port);
  builder.RegisterService(&service);
  builder.SetMaxReceiveMessageSize(o.ReceiveLimitBytes());
  // No SO_REUSEPORT: gRPC would clone the listening socket (one more per polling set, a second
  // port when the port is 0), and another process could bind the same port.
  builder.AddChannelArgument(GRPC_ARG_ALLOW_REUSEPORT, 0);
  builder.SetMaxSendMessageSize(INT_MAX);
  // Takes are megabytes: let HTTP/2 flow control open the window wide at once, not grow it.
  builder.AddChannelArgument("grpc.http2.lookahead_bytes", 16 << 20);
  builder.AddChannelArgument("grpc.http2.max_frame_size", 4 << 20);
  const int n =
      threads > 0 ? threads : static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  builder.SetSyncServerOption(grpc::ServerBuilder::SyncServerOption::MAX_POLLERS, n);
  // gRPC's sync server refuses calls ("Server Threadpool Exhausted") beyond its thread budget: make
  // room for every admitted synthesis call plus the pollers and the cheap calls (health, info,
  // queries), so that the in-flight limit is what a busy client meets, with its clear message.
  builder.SetResourceQuota(
      grpc::ResourceQuota("fingersynth").SetMaxThreads(o.max_in_flight + 2 * n + 8));
  std::unique_ptr<grpc::Server> server = builder.BuildAndStart();
  if (!server || port == 0) {
    std::fprintf(stderr, "fingersynth-server: cannot listen on %s\n", address->c_str());
    return 1;
  }
  grpc::HealthCheckServiceInterface* health = server->GetHealthCheckService();
  health->SetServingStatus(false);
  const std::string host = address->substr(0, address->rfind(':'));
  // Replicas tell themselves apart by this; the PID only when host details are exposed.
  std::random_device entropy;
  service.instance =
      o.expose_host_details
          ? absl::StrCat(host, ":", port, " pid ", getpid())
          : absl::StrCat(
                host, ":", port, " id ",
                absl::Hex((static_cast<uint64_t>(entropy()) << 32) | entropy(), absl::kZeroPad16));
  std::printf("listening on %s:%d\n", host.c_str(), port);
  std::fflush(stdout);
  if (!port_file.empty()) {
    if (absl::Status s = fs::WriteFileAtomically(port_file, absl::StrCat(port, "\n")); !s.ok()) {
      std::fprintf(stderr, "fingersynth-server: %s\n", std::string(s.message()).c_str());
    }
  }

  // Signals during loading count too: the waiter runs from here on.
  std::atomic<bool> stop{false};
  std::thread waiter([&] {
    int sig = 0;
    sigwait(&signals, &sig);
    std::fprintf(stderr, "fingersynth-server: signal %d: draining (grace %.1f s)\n", sig, grace_s);
    stop.store(true);
    health->SetServingStatus(false);
    service.StartDraining();
    // The synthesis calls finish before gRPC's shutdown starts: it closes a connection as soon as
    // its last stream's final bytes are handed to the kernel, and a socket closed with unread input
    // (the client's flow-control updates) is reset, which discards the part of a large answer the
    // client has not read yet. So: wait for the handlers, linger, then shut down.
    using Clock = fs::service::FingerSynthesisService::Clock;
    const auto ms = [](double s) {
      return std::chrono::milliseconds(static_cast<int64_t>(s * 1e3));
    };
    const Clock::time_point end = Clock::now() + ms(grace_s);
    while (service.synthesis_in_flight() > 0 && Clock::now() < end) {
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    const Clock::time_point linger_until =
        std::min(end, service.last_synthesis_end() + ms(linger_s));
    if (Clock::now() < linger_until) std::this_thread::sleep_until(linger_until);
    // What is left of the grace period for the other calls (cancelled after it).
    server->Shutdown(std::chrono::system_clock::now() +
                     std::max(Clock::duration::zero(), end - Clock::now()));
  });

  // A database staged by another process: wait for it to appear (a rename makes it whole).
  const auto wait_until = std::chrono::steady_clock::now() +
                          std::chrono::milliseconds(static_cast<int64_t>(wait_db_s * 1e3));
  std::error_code exists_ec;
  while (wait_db_s > 0 && !std::filesystem::exists(db_path, exists_ec) && !stop.load() &&
         std::chrono::steady_clock::now() < wait_until) {
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  if (stop.load()) {  // SIGTERM while waiting
    server->Wait();
    waiter.join();
    std::fprintf(stderr, "fingersynth-server: stopped before loading\n");
    return 0;
  }
  const auto t0 = std::chrono::steady_clock::now();
  if (absl::Status s = service.Load(db_path); !s.ok()) {
    std::fprintf(stderr, "fingersynth-server: %s\n", std::string(s.message()).c_str());
    // Stop the waiter and the server.
    pthread_kill(waiter.native_handle(), SIGTERM);
    waiter.join();
    server->Wait();
    return 1;
  }
  if (!stop.load()) {
    health->SetServingStatus(true);
    std::fprintf(stderr, "fingersynth-server: %s loaded in %.2f s; SERVING on %s:%d (%s)\n",
                 db_path.c_str(),
                 std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(),
                 host.c_str(), port, memory.Describe().c_str());
  }
  // Freed memory back to the kernel once the server has been idle for a while after calls (what a
  // burst of large requests leaves in the arenas); checked every 100 ms until shutdown.
  std::thread releaser([&] {
    using Clock = fs::service::FingerSynthesisService::Clock;
    const auto idle = std::chrono::milliseconds(static_cast<int64_t>(memory.idle_release_s * 1e3));
    const int64_t growth = static_cast<int64_t>(memory.idle_release_growth_mib) << 20;
    Clock::time_point released_for{};                     // the last call end a release followed
    int64_t free_after = fs::service::MallocFreeBytes();  // at the last release
    while (memory.idle_release_s > 0 && !stop.load()) {
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
      const Clock::time_point last = service.last_call_end();
      if (service.calls_in_flight() > 0 || Clock::now() - last < idle) continue;
      if (last == released_for && fs::service::MallocFreeBytes() < free_after + growth) continue;
      released_for = last;
      const fs::service::ReleasedMemory r = fs::service::ReleaseFreeMemory();
      free_after = r.malloc_free;
      std::fprintf(stderr,
                   "fingersynth-server: idle: resident %.1f MiB -> %.1f MiB (malloc: %.1f MiB in "
                   "use, %.1f MiB free)\n",
                   r.rss_before / 1048576.0, r.rss_after / 1048576.0, r.malloc_in_use / 1048576.0,
                   r.malloc_free / 1048576.0);
    }
  });
  server->Wait();
  waiter.join();
  releaser.join();
  std::fprintf(stderr, "fingersynth-server: stopped\n");
  return 0;
}
