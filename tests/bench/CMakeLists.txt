# Benchmark-only C++: `snell-bench`, the raw-Embree ceiling and the renderer's
# throughput measured side by side in one process (tests/bench/README.md).
add_executable(snell-bench cpp/snell_bench.cpp cpp/ray_recorder.cpp)
target_link_libraries(snell-bench PRIVATE snell_renderer_internal TBB::tbb)

# Peak RSS of a command without the harness's own memory (see its header).
add_executable(snell-peak-rss cpp/peak_rss.cpp)
