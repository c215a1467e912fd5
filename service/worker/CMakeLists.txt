# snell-worker: leases tile tasks from a coordinator over gRPC and renders them
# with the renderer library. No file here includes OpenImageIO (pitfall 2).
find_package(OpenSSL REQUIRED)  # SHA-256 of mesh blobs; gRPC links OpenSSL already
find_package(Threads REQUIRED)

# Everything but main, so that tests/worker links the worker's own classes.
add_library(snell_worker_lib STATIC
  worker.cpp
  client.cpp
  caches.cpp
  memory_cache.cpp
  memory.cpp
  heartbeat.cpp
  reporter.cpp
  stop.cpp
  log.cpp
)
target_include_directories(snell_worker_lib PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(snell_worker_lib PUBLIC snell_renderer snell_proto OpenSSL::Crypto Threads::Threads)

add_executable(snell-worker main.cpp)
target_link_libraries(snell-worker PRIVATE snell_worker_lib CLI11::CLI11)
