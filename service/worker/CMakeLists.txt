# snell-worker: leases tile tasks from a coordinator over gRPC and renders them
# with the renderer library. No file here includes OpenImageIO (pitfall 2).
find_package(OpenSSL REQUIRED)  # SHA-256 of mesh blobs; gRPC links OpenSSL already
find_package(Threads REQUIRED)

add_executable(snell-worker
  main.cpp
  worker.cpp
  client.cpp
  caches.cpp
  heartbeat.cpp
  stop.cpp
  log.cpp
)
target_link_libraries(snell-worker PRIVATE snell_renderer snell_proto CLI11::CLI11 OpenSSL::Crypto Threads::Threads)
