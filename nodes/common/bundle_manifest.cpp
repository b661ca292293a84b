// The performer bundle manifest (see bundle_manifest.hpp).
#include "common/bundle_manifest.hpp"

#include "common/binary_file.hpp"

#include <filesystem>
#include <sstream>

namespace moodflow {
namespace {

namespace fs = std::filesystem;

Result<toml::table> parse(const fs::path& manifest) {
  try {
    return toml::parse_file(manifest.string());
  } catch (const toml::parse_error& e) {
    return invalid_argument(manifest.string() + ":" + std::to_string(e.source().begin.line) + ":" +
                            std::to_string(e.source().begin.column) + ": error: " + std::string(e.description()));
  }
}

}  // namespace

std::string manifest_position(const std::string& manifest_path, const toml::node* n) {
  std::string s = manifest_path;
  if (n != nullptr && n->source().begin.line > 0) {
    s += ":" + std::to_string(n->source().begin.line) + ":" + std::to_string(n->source().begin.column);
  }
  return s;
}

Result<toml::table> load_bundle_manifest(const std::string& bundle_dir) {
  const fs::path dir(bundle_dir), manifest = dir / kBundleManifest;
  if (!fs::is_directory(dir)) return not_found("performer bundle '" + dir.string() + "': not a directory");
  if (!fs::exists(manifest)) return not_found("performer bundle '" + dir.string() + "': no " + kBundleManifest);
  auto doc = parse(manifest);
  if (!doc) return doc.status();
  const auto* format = doc->get_as<std::string>("format");
  if (format == nullptr || format->get() != kBundleFormat) {
    return invalid_argument(manifest_position(manifest.string(), doc->get("format")) +
                            ": error: not a performer bundle: 'format' must be \"" + kBundleFormat + "\"");
  }
  return doc;
}

Status update_bundle_manifest(const std::string& bundle_dir, const std::string& key, toml::table table) {
  const fs::path dir(bundle_dir), manifest = dir / kBundleManifest;
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec) return io_error("performer bundle '" + dir.string() + "': cannot create: " + ec.message());
  toml::table doc;
  if (fs::exists(manifest)) {
    auto d = parse(manifest);
    if (!d) return d.status();
    doc = std::move(*d);
  }
  doc.insert_or_assign("format", kBundleFormat);
  doc.insert_or_assign(key, std::move(table));
  std::ostringstream text;
  text << "# moodflow performer bundle: one table per capability, each naming its model files\n" << doc << "\n";
  return write_file_atomically(manifest.string(), text.str(), "performer bundle '" + manifest.string() + "': ");
}

}  // namespace moodflow
