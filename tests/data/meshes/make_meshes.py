"""Writes the small mesh files in this folder: test inputs of the mesh import
(tests/renderer/test_mesh_import.cpp) and seeds of its fuzz targets
(tests/fuzz). Run it after changing it; its output is committed."""
import json
import struct
from pathlib import Path

HERE = Path(__file__).resolve().parent
TRIANGLE = [(-1.0, 0.0, 0.0), (1.0, 0.0, 0.0), (0.0, 1.5, 0.0)]


def obj_files():
    (HERE / "triangle.obj").write_text("# one triangle\nv -1 0 0\nv 1 0 0\nv 0 1.5 0\nf 1 2 3\n")
    hexagon = "".join(f"v {x} {y} 0\n" for x, y in [(2, 0), (1, 2), (-1, 2), (-2, 0), (-1, -2), (1, -2)])
    (HERE / "quad_and_hexagon.obj").write_text(
        "o quad\nv 0 0 1\nv 1 0 1\nv 1 1 1\nv 0 1 1\nvn 0 0 1\nf 1//1 2//1 3//1 4//1\n"
        "o hexagon\n" + hexagon + "f -6 -5 -4 -3 -2 -1\n")
    # Materials are another file, which an import never opens.
    (HERE / "triangle_mtllib.obj").write_text(
        "mtllib ../../../../etc/passwd\nmtllib /etc/passwd\nv -1 0 0\nv 1 0 0\nv 0 1.5 0\nusemtl x\nf 1 2 3\n")


def ply_header(encoding, extra=""):
    return (f"ply\nformat {encoding} 1.0\ncomment one triangle\nelement vertex 3\nproperty float x\n"
            f"property float y\nproperty float z\n{extra}element face 1\n"
            "property list uchar int vertex_indices\nend_header\n")


def ply_files():
    body = "".join(f"{x} {y} {z}\n" for x, y, z in TRIANGLE) + "3 0 1 2\n"
    (HERE / "triangle_ascii.ply").write_text(ply_header("ascii") + body)
    data = b"".join(struct.pack("<3f", *v) for v in TRIANGLE) + struct.pack("<B3i", 3, 0, 1, 2)
    (HERE / "triangle_binary.ply").write_bytes(ply_header("binary_little_endian").encode() + data)
    data = b"".join(struct.pack(">3f", *v) for v in TRIANGLE) + struct.pack(">B3i", 3, 0, 1, 2)
    (HERE / "triangle_big_endian.ply").write_bytes(ply_header("binary_big_endian").encode() + data)


def glb(doc, bin_chunk=b""):
    """A binary glTF: header, JSON chunk (space padded), optional BIN chunk (zero padded)."""
    text = json.dumps(doc, separators=(",", ":")).encode()
    text += b" " * (-len(text) % 4)
    out = struct.pack("<II", len(text), 0x4E4F534A) + text
    if bin_chunk:
        bin_chunk += b"\0" * (-len(bin_chunk) % 4)
        out += struct.pack("<II", len(bin_chunk), 0x004E4942) + bin_chunk
    return struct.pack("<4sII", b"glTF", 2, 12 + len(out)) + out


def triangle_doc(nodes=None, external=None):
    """One triangle; `external` puts its data in a second buffer (the first is always the BIN chunk)."""
    buffers = [{"byteLength": 44}] + ([external] if external else [])
    return {
        "asset": {"version": "2.0"},
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": nodes or [{"mesh": 0}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "indices": 1}]}],
        "buffers": buffers,
        "bufferViews": [{"buffer": len(buffers) - 1, "byteOffset": 0, "byteLength": 36},
                        {"buffer": len(buffers) - 1, "byteOffset": 36, "byteLength": 6}],
        "accessors": [{"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3",
                       "min": [-1, 0, 0], "max": [1, 1.5, 0]},
                      {"bufferView": 1, "componentType": 5123, "count": 3, "type": "SCALAR"}],
    }


TRIANGLE_BIN = b"".join(struct.pack("<3f", *v) for v in TRIANGLE) + struct.pack("<3H", 0, 1, 2)


def glb_files():
    (HERE / "triangle.glb").write_bytes(glb(triangle_doc(), TRIANGLE_BIN))
    # Two nodes draw the one mesh: an import flattens it into two triangles.
    nodes = [{"children": [1, 2]}, {"mesh": 0}, {"mesh": 0, "translation": [0, 0, 2]}]
    (HERE / "instanced.glb").write_bytes(glb(triangle_doc(nodes), TRIANGLE_BIN))
    # The attack of issue 10: a buffer in another file, named by a relative path.
    (HERE / "external_buffer.glb").write_bytes(
        glb(triangle_doc(external={"byteLength": 44, "uri": "../../../../etc/passwd"}), TRIANGLE_BIN))


if __name__ == "__main__":
    obj_files()
    ply_files()
    glb_files()
