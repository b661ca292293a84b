// The performer bundle's manifest, DIR/performer.toml: one TOML table per capability ([face], [bilinear], ...)
// beside the model files they name. Each capability reads and replaces only its own table.
#pragma once

#include <moodflow/status.hpp>
#include <string>
#include <toml++/toml.h>

namespace moodflow {

inline constexpr const char* kBundleManifest = "performer.toml";
inline constexpr const char* kBundleFormat = "moodflow-performer";

// Parses DIR/performer.toml and checks `format`. Errors name the directory or the file (syntax errors with
// line:column).
Result<toml::table> load_bundle_manifest(const std::string& bundle_dir);

// Creates DIR if needed and sets table `key` of its manifest to `table` (keeping every other table), written to
// a temporary file and renamed.
Status update_bundle_manifest(const std::string& bundle_dir, const std::string& key, toml::table table);

// "FILE:LINE:COLUMN" of a manifest node (just FILE when the node has no position).
std::string manifest_position(const std::string& manifest_path, const toml::node* node);

}  // namespace moodflow
