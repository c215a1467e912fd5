// snell_renderer: the renderer's functions the coordinator calls, so that it
// checks uploads with the very code a worker runs. Each function releases the
// GIL while it works, so a thread pool runs them in parallel, off the event loop.
//
// Errors: snell_renderer.InputError(ValueError), with .field (the field path,
// empty for the input as a whole) and .message (without the path).
#include <pybind11/eval.h>
#include <pybind11/pybind11.h>

#include "snell/scene.h"

namespace py = pybind11;

namespace {

// Defined in Python so that it takes (field, message) like the coordinator's own error.
const char* kInputErrorSource = R"(
class InputError(ValueError):
    """Bad input: `field` is the path of the offending field, `message` what is wrong with it."""

    def __init__(self, field, message):
        super().__init__(f"{field}: {message}" if field else message)
        self.field = field
        self.message = message
)";

py::object define_input_error(py::module_& m) {
  py::dict scope;
  scope["__name__"] = m.attr("__name__");
  py::exec(kInputErrorSource, py::module_::import("builtins").attr("__dict__"), scope);
  py::object cls = scope["InputError"];
  m.attr("InputError") = cls;
  return cls;
}

void bind_mesh(py::module_& m) {
  py::class_<snell::MeshInfo>(m, "MeshInfo", "What inspect_mesh found in a mesh file.")
      .def_readonly("format", &snell::MeshInfo::format, "'obj', 'ply' or 'glb'")
      .def_readonly("bytes", &snell::MeshInfo::bytes)
      .def_readonly("vertices", &snell::MeshInfo::vertices, "after welding identical vertices")
      .def_readonly("triangles", &snell::MeshInfo::triangles, "after triangulation")
      .def_readonly("polygons", &snell::MeshInfo::polygons, "faces of more than 3 vertices")
      .def_readonly("max_polygon_vertices", &snell::MeshInfo::max_polygon_vertices)
      .def_readonly("normals", &snell::MeshInfo::normals)
      .def("__repr__", [](const snell::MeshInfo& i) {
        return "MeshInfo(format='" + i.format + "', bytes=" + std::to_string(i.bytes) + ", vertices=" +
               std::to_string(i.vertices) + ", triangles=" + std::to_string(i.triangles) + ")";
      });
  m.def(
      "inspect_mesh",
      [](py::bytes data, const std::string& name, const std::string& field) {
        std::string bytes = data;  // a copy, so the GIL can be released while it is read
        py::gil_scoped_release unlocked;
        return snell::inspect_mesh(bytes, name, field);
      },
      py::arg("data"), py::arg("name"), py::arg("field"),
      "Import a mesh file as a worker would, opening no other file. `name` is the uploaded file's name (its "
      "extension gives the format: .obj, .ply or .glb); `field` is the path errors name. Returns a MeshInfo, or "
      "raises InputError for a format not accepted, a reference to another file, an empty or unreadable file, or "
      "one over a limit.");
  const snell::MeshLimits limits;
  py::dict d;
  d["max_bytes"] = limits.max_bytes;
  d["max_vertices"] = limits.max_vertices;
  d["max_triangles"] = limits.max_triangles;
  d["max_polygon_vertices"] = limits.max_polygon_vertices;
  d["max_triangulation_work"] = limits.max_triangulation_work;
  d["max_node_depth"] = limits.max_node_depth;
  m.attr("MESH_LIMITS") = d;
}

// Messages may quote what a user sent (a file name, a JSON key), which need not be UTF-8.
py::str text(const std::string& s) {
  return py::reinterpret_steal<py::str>(PyUnicode_DecodeUTF8(s.data(), Py_ssize_t(s.size()), "replace"));
}

}  // namespace

PYBIND11_MODULE(snell_renderer, m) {
  m.doc() = "The Snell renderer's checks of untrusted input, for the coordinator.";
  // Never destroyed: it must outlive every translation, up to interpreter shutdown.
  static const auto* input_error = new py::object(define_input_error(m));
  py::register_exception_translator([](std::exception_ptr p) {
    try {
      if (p) std::rethrow_exception(p);
    } catch (const snell::InputError& e) {
      py::object error = (*input_error)(text(e.field()), text(e.message()));
      PyErr_SetObject(input_error->ptr(), error.ptr());
    }
  });
  bind_mesh(m);
}
