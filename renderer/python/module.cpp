// snell_renderer: the renderer's functions the coordinator calls, so that it
// checks uploads with the very code a worker runs. Each function releases the
// GIL while it works, so a thread pool runs them in parallel, off the event loop.
//
// Errors: snell_renderer.InputError(ValueError), with .field (the field path,
// empty for the input as a whole) and .message (without the path).
#include <pybind11/eval.h>
#include <pybind11/pybind11.h>

#include "schema/json.h"
#include "schema/rules.h"
#include "snell/render.h"
#include "snell/scene.h"
#include "snell/tile_buffer.h"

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

// An InputError of a part of a request, named from the request's root: "scene" + "camera.width".
template <class F>
auto under(const std::string& path, F&& f) {
  try {
    return f();
  } catch (const snell::InputError& e) {
    throw snell::InputError(snell::join_path(path, e.field()), e.message());
  }
}

// The scene and parameter checks the CLI and the worker run, for the coordinator's
// submissions: one parser, one set of rules, one wording.
void bind_validation(py::module_& m) {
  m.def(
      "check_json",
      [](const std::string& text, const std::string& document) {
        py::gil_scoped_release unlocked;
        snell::check_json_structure(text, document, /*nested_arrays=*/true, /*outer_levels=*/1);
      },
      py::arg("text"), py::arg("document") = "",
      "The strict structural pass over JSON text that holds scenes (an HTTP request body): nesting depth, "
      "duplicate keys (the scene it holds nests at most MAX_JSON_DEPTH deep), NaN and Infinity, numbers that overflow a double, invalid UTF-8 and lone surrogates. "
      "Field paths start at the root; errors of the text as a whole name `document`.");
  m.def(
      "parse_scene",
      [](const std::string& text, const std::string& path) {
        std::string out;
        {
          py::gil_scoped_release unlocked;
          out = under(path, [&] {
            snell::v1::Scene scene = snell::parse_scene_json(text);
            snell::apply_defaults_and_validate(scene);
            return scene.SerializeAsString();
          });
        }
        return py::bytes(out);
      },
      py::arg("text"), py::arg("path") = "",
      "Scene JSON to a serialized snell.v1.Scene with every default filled, checked as `snell render` checks "
      "it (strict parse, rules, cross-field checks). Raises InputError with the field path under `path`.");
  m.def(
      "parse_params",
      [](const std::string& integrator, const std::string& text, const std::string& path) {
        std::string out;
        {
          py::gil_scoped_release unlocked;
          out = under(path, [&] {
            snell::v1::Integrator config;
            const auto* field = config.GetDescriptor()->FindFieldByName(integrator);
            if (!field || field->containing_oneof() == nullptr) throw snell::InputError("", "unknown integrator");
            google::protobuf::Message* params = config.GetReflection()->MutableMessage(&config, field);
            snell::parse_json_strict(text, *params);
            snell::apply_rule_defaults(*params);
            snell::check_rules(*params);
            return config.SerializeAsString();
          });
        }
        return py::bytes(out);
      },
      py::arg("integrator"), py::arg("text"), py::arg("path") = "",
      "An integrator's parameters (JSON of its message in the Integrator oneof) to a serialized "
      "snell.v1.Integrator with every default filled and every rule checked.");
  m.attr("MAX_JSON_DEPTH") = snell::kMaxJsonDepth;
  m.attr("REPLICAS") = snell::kReplicas;  // the independent replicas a pixel's samples are dealt to
  m.def("units_that_fit", &snell::units_that_fit, py::arg("seconds_left"), py::arg("seconds_per_unit"),
        "The last units of a time budget: what fits in the time left, to the nearest unit (render.h).");
  m.def("must_be", &snell::must_be, py::arg("op"), py::arg("bound"),
        "The wording of a bound, as every rule states it: must_be('>=', 1) == 'must be >= 1'.");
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
  bind_validation(m);
}
