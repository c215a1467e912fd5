// The mesh file formats Snell accepts, and the checks made on a file's
// structure before Assimp reads it.
//
// - OBJ: the common interchange format for geometry. Text, one line per
//   vertex or face; its materials (`mtllib`) are other files and are ignored,
//   since a scene gives each shape its material.
// - PLY: what scanners and geometry tools write; compact binary or text, one
//   file, no references.
// - Binary glTF (.glb): the modern interchange format, with its buffers
//   embedded in the one file.
//
// Not accepted: .gltf (its buffers and images are usually other files), and
// Assimp's other forty-odd importers (FBX, COLLADA, Blender, 3DS, ...), whose
// parsers would all be exposed to untrusted bytes for geometry these three
// formats carry as well.
#pragma once

#include <string>

#include "snell/scene.h"

namespace snell {

enum class MeshFormat { kObj, kPly, kGlb };

// "obj", "ply" or "glb".
const char* format_name(MeshFormat format);

// The format of a mesh file called `name`: by its extension, or by content
// when the name has none (a blob known only by its sha256). Throws InputError
// naming `field` for any other extension, or content that is not the format.
MeshFormat mesh_format(const std::string& bytes, const std::string& name, const std::string& field);

// Checks of what Assimp's importer for the format would trust or recurse
// over: an OBJ's face indices, a PLY header's counts and every list length in
// its body, a glTF's chunks, the depth of its JSON, buffers that live in other
// files, the node hierarchy and the data its primitives refer to. Throws
// InputError naming `field`.
void check_mesh_structure(const std::string& bytes, MeshFormat format, const std::string& field,
                          const MeshLimits& limits);

}  // namespace snell
