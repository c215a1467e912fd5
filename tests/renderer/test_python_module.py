"""snell_renderer, the renderer's Python module: the coordinator checks an
uploaded mesh with the code a worker imports it with, and gets the field path."""
import threading
from pathlib import Path

import pytest

import snell_renderer

MESHES = Path(__file__).resolve().parents[1] / "data" / "meshes"
FIELD = "scene.shapes[0].mesh.file"


def test_inspect_mesh_counts_what_a_worker_will_build():
    info = snell_renderer.inspect_mesh((MESHES / "quad_and_hexagon.obj").read_bytes(), "quad_and_hexagon.obj", FIELD)
    assert (info.format, info.vertices, info.triangles, info.polygons, info.max_polygon_vertices) == ("obj", 10, 6, 2, 6)
    assert snell_renderer.inspect_mesh((MESHES / "instanced.glb").read_bytes(), "m.glb", FIELD).triangles == 2


@pytest.mark.parametrize("data, name, message", [
    (b"", "empty.obj", "is empty"),
    ((MESHES / "external_buffer.glb").read_bytes(), "external_buffer.glb", "buffers[1].uri refers to a file outside"),
    (b"Kaydara FBX Binary", "model.fbx", "mesh format '.fbx' is not accepted"),
    ((MESHES / "triangle.obj").read_bytes(), "model.gltf", "upload a binary glTF (.glb)"),
])
def test_bad_uploads_raise_input_error_with_the_field(data, name, message):
    with pytest.raises(snell_renderer.InputError) as e:
        snell_renderer.inspect_mesh(data, name, FIELD)
    assert e.value.field == FIELD
    assert message in e.value.message
    assert str(e.value) == f"{FIELD}: {e.value.message}"
    assert isinstance(e.value, ValueError)


def test_a_message_quoting_bytes_that_are_not_utf8_still_arrives():
    with pytest.raises(snell_renderer.InputError) as e:
        snell_renderer.inspect_mesh(b"ply\nformat ascii 1.0\n\xff\xfe 1\nend_header\n", "m.ply", FIELD)
    assert "unknown keyword '\ufffd\ufffd'" in e.value.message


def test_limits_are_the_renderers():
    assert snell_renderer.MESH_LIMITS["max_polygon_vertices"] == 1024
    assert snell_renderer.MESH_LIMITS["max_bytes"] == 256 * 1024 * 1024


def test_inspect_from_several_threads_at_once():
    """The coordinator calls it from a thread pool (it releases the GIL while it works)."""
    data = (MESHES / "triangle_binary.ply").read_bytes()
    results = []
    threads = [threading.Thread(target=lambda: results.append(snell_renderer.inspect_mesh(data, "t.ply", FIELD)))
               for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert [r.triangles for r in results] == [1, 1, 1, 1]
