#include "caches.h"

#include <openssl/evp.h>

#include <stdexcept>

#include "log.h"

namespace snell::worker {

Caches::Caches(Client& client) : client_(client), device_(make_device()) {}

Renderer& Caches::renderer_for(const v1::TileTask& task) {
  const std::string key = task.scene_id() + "/" + task.integrator().SerializeAsString();
  if (auto* r = renderers_.find(key)) return **r;
  auto scene = built_scene(task.scene_id());
  std::shared_ptr<Renderer> renderer = Renderer::create(scene, task.integrator());
  return *renderers_.put(key, std::move(renderer));
}

std::shared_ptr<const Scene> Caches::built_scene(const std::string& scene_id) {
  if (auto* s = scenes_.find(scene_id)) return *s;
  v1::Scene description = fetch_scene(scene_id);
  // The coordinator checked the scene too, but the renderer's rules are the authority.
  apply_defaults_and_validate(description);
  auto scene = build_scene(device_, description, blob_reader());
  const auto& report = build_report(*scene);
  log("built scene ", scene_id.substr(0, 12), ": ", report.triangles(), " triangles, ", report.shapes(),
      " shapes in ", report.build_seconds(), " s");
  return scenes_.put(scene_id, std::move(scene));
}

v1::Scene Caches::fetch_scene(const std::string& scene_id) {
  v1::GetSceneReply reply = client_.get_scene(scene_id);
  for (const auto& sha : reply.blobs()) blob(sha);  // every mesh travels once, before the build needs it
  return std::move(*reply.mutable_scene());
}

const std::string& Caches::blob(const std::string& sha256) {
  if (auto* b = blobs_.find(sha256)) return **b;
  auto data = std::make_shared<std::string>(client_.get_blob(sha256));
  if (sha256_hex(*data) != sha256)
    throw std::runtime_error("blob " + sha256 + " arrived corrupted (its sha256 differs)");
  log("fetched blob ", sha256.substr(0, 12), " (", data->size(), " bytes)");
  return *blobs_.put(sha256, std::move(data));
}

MeshReader Caches::blob_reader() {
  // A worker reads meshes only from the coordinator's content store, never from its own disk.
  return [this](const v1::Mesh& mesh, const std::string& field) -> std::string {
    if (mesh.blob().empty())
      throw InputError(field + ".file", "a worker reads meshes only from uploaded blobs, not from files");
    return blob(mesh.blob());
  };
}

std::string sha256_hex(const std::string& data) {
  unsigned char digest[EVP_MAX_MD_SIZE];
  unsigned int length = 0;
  if (!EVP_Digest(data.data(), data.size(), digest, &length, EVP_sha256(), nullptr))
    throw std::runtime_error("SHA-256 failed");
  static const char* hex = "0123456789abcdef";
  std::string out;
  for (unsigned int i = 0; i < length; ++i) {
    out += hex[digest[i] >> 4];
    out += hex[digest[i] & 15];
  }
  return out;
}

}  // namespace snell::worker
