// The web bridge's static files (`serve --web`): which file of the page's folder an HTTP request
// path names, and its MIME type. Only regular files inside the folder are served: no "..", no
// hidden names, no symbolic link that leads out, no directory listings, whatever the path says.
// Pure functions (no sockets), so the resolution is tested and fuzzed on its own.
#pragma once

#include <string>

namespace ap::serve {

struct WebFile {
  int status = 404;  // 200: serve `path`; 403 (refused) or 404 (no such page file) otherwise
  std::string path;  // the file, resolved (only with status 200)
  const char* mime = nullptr;
  std::string why;  // for the log when refused
};

// The MIME type of a page file by its extension (.html, .js, .mjs, .wasm, .json, .css, .png,
// .svg, .ico, .txt, .csv, .map, .safetensors), or nullptr for any other (not served).
const char* WebMimeType(const std::string& path);

// `root` is the page's folder as CanonicalWebRoot gives it; `url_path` the request's path, already
// percent-decoded, without the query ("/" is /index.html).
WebFile ResolveWebPath(const std::string& root, const std::string& url_path);

// The folder's canonical path; throws ap::Error when it is missing or not a folder.
std::string CanonicalWebRoot(const std::string& dir);

}  // namespace ap::serve
