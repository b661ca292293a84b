// moodflow view FILE.glb|.gltf|.vrm [--audio SPEECH] [--port N] [--bind ADDR]: the file's animation played on its own
// model in the browser, with the sound in sync (the page: web/page/view.{html,js}). The server is
// output/model/web_server.hpp's: 127.0.0.1 and a free port by default, a random token in the printed URL. The
// speech is decoded here (any file FFmpeg reads) and served as a WAV, which every browser plays. Ctrl-C stops it.
#include <fmt/format.h>

#include <chrono>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <thread>

#include "commands.hpp"
#include "io/model/audio_reader.hpp"
#include "io/model/av_reader.hpp"
#include "output/model/web_server.hpp"
#include "output/model/web_site.hpp"

namespace moodflow::app {

namespace fs = std::filesystem;

namespace {

// A .gltf whose buffers or images are separate files cannot be served as one asset: say so.
Status check_self_contained(const std::string& path, const std::string& bytes) {
  nlohmann::json j = nlohmann::json::parse(bytes, nullptr, false);
  if (j.is_discarded()) return invalid_argument(fmt::format("{}: not a glTF JSON file", path));
  for (const char* key : {"buffers", "images"}) {
    if (!j.contains(key) || !j[key].is_array()) continue;
    for (const auto& b : j[key]) {
      if (b.contains("uri") && b["uri"].is_string() && b["uri"].get<std::string>().rfind("data:", 0) != 0)
        return invalid_argument(fmt::format("{}: refers to the separate file '{}'; give the .glb (or a .gltf with embedded buffers)", path, b["uri"].get<std::string>()));
    }
  }
  return Status::ok();
}

Result<web::Asset> speech_wav(const std::string& path) {
  auto audio = media::decode_audio_track(path);
  if (!audio) return audio.status();
  auto dir = web::PrivateDir::create();
  if (!dir) return dir.status();
  const std::string tmp = dir->file("speech.wav");
  auto w = media::WavWriter::open(tmp, audio->rate, 1, false);
  if (!w) return w.status();
  Status st = (*w)->write(audio->samples.data(), static_cast<std::int64_t>(audio->samples.size()));
  if (st.is_ok()) st = (*w)->close();
  if (!st.is_ok()) return st;
  return web::file_asset(tmp, "audio/wav");
}

}  // namespace

int cmd_view(const ViewArgs& a) {
  const std::string ext = fs::path(a.file).extension().string();
  if (ext != ".glb" && ext != ".gltf" && ext != ".vrm") {
    fmt::print(stderr, "moodflow view: {}: not a .glb, .gltf or .vrm file\n", a.file);
    return 2;
  }
  if (!inputs_exist("view", {{"file", a.file}}) || (!a.audio.empty() && !inputs_exist("view", {{"audio", a.audio}}))) return 2;
  auto site = web::page_site(web::Page::kView);
  if (!site) {
    fmt::print(stderr, "moodflow view: {}\n", site.status().message());
    return 1;
  }
  auto model = web::file_asset(a.file, ext == ".gltf" ? "model/gltf+json" : "model/gltf-binary");
  if (!model) {
    fmt::print(stderr, "moodflow view: {}\n", model.status().message());
    return 1;
  }
  if (ext == ".gltf") {
    if (Status st = check_self_contained(a.file, *model->bytes); !st.is_ok()) {
      fmt::print(stderr, "moodflow view: {}\n", st.message());
      return 1;
    }
  }
  nlohmann::json info{{"name", fs::path(a.file).filename().string()}, {"audio", !a.audio.empty()}, {"model", "/model"}};
  site->assets.emplace("/model", std::move(*model));
  if (!a.audio.empty()) {
    auto wav = speech_wav(a.audio);
    if (!wav) {
      fmt::print(stderr, "moodflow view: {}\n", wav.status().message());
      return 1;
    }
    info["audio_name"] = fs::path(a.audio).filename().string();
    site->assets.emplace("/audio.wav", std::move(*wav));
  }
  site->assets.emplace("/info.json", web::Asset{"application/json", std::make_shared<const std::string>(info.dump())});
  web::Options o;
  o.bind = a.bind;
  o.port = a.port;
  auto server = web::Server::start(std::move(*site), std::move(o));
  if (!server) {
    fmt::print(stderr, "moodflow view: {}\n", server.status().message());
    return 1;
  }
  if (!web::is_loopback(a.bind))
    fmt::print(stderr, "moodflow view: listening on {}, not only on this machine: whoever reaches it with the token sees the file\n", a.bind);
  fmt::print("{}\n", (*server)->url());
  std::fflush(stdout);
  fmt::print(stderr, "moodflow view: serving {} (Ctrl-C stops)\n", a.file);
  install_signal_handlers();
  while (!g_interrupt.load()) std::this_thread::sleep_for(std::chrono::milliseconds(100));
  const web::Counters c = (*server)->counters();
  fmt::print(stderr, "moodflow view: {} requests answered, {} refused\n", c.requests, c.refused);
  return 0;
}

}  // namespace moodflow::app
