# The renderer's input layer: the code that turns untrusted scene and mesh
# bytes into checked messages and mesh data. One list, used by the library
# (renderer/CMakeLists.txt) and by the fuzz targets (tests/fuzz/), which build
# it again with sanitizers.
set(SNELL_INPUT_SOURCES
  src/schema/rules.cpp
  src/schema/json.cpp
  src/scene/parse.cpp
  src/scene/budget.cpp
  src/scene/mesh_formats.cpp
  src/scene/mesh_io.cpp
)
