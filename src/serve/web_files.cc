// Page file resolution for the web bridge (see web_files.h).
#include "serve/web_files.h"

#include <sys/stat.h>

#include <cerrno>
#include <climits>
#include <cstdlib>
#include <cstring>

#include "core/error.h"

namespace ap::serve {

const char* WebMimeType(const std::string& path) {
  static const struct {
    const char* ext;
    const char* mime;
  } kTypes[] = {{".html", "text/html; charset=utf-8"},
                {".js", "text/javascript"},
                {".mjs", "text/javascript"},
                {".wasm", "application/wasm"},
                {".json", "application/json"},
                {".css", "text/css"},
                {".png", "image/png"},
                {".svg", "image/svg+xml"},
                {".ico", "image/x-icon"},
                {".txt", "text/plain; charset=utf-8"},
                {".csv", "text/csv; charset=utf-8"},
                {".map", "application/json"},
                {".safetensors", "application/octet-stream"}};
  const std::size_t slash = path.rfind('/');
  const std::size_t dot = path.rfind('.');
  if (dot == std::string::npos || (slash != std::string::npos && dot < slash)) return nullptr;
  const std::string ext = path.substr(dot);
  for (const auto& t : kTypes)
    if (ext == t.ext) return t.mime;
  return nullptr;
}

namespace {

WebFile Refuse(int status, std::string why) {
  WebFile f;
  f.status = status;
  f.why = std::move(why);
  return f;
}

}  // namespace

WebFile ResolveWebPath(const std::string& root, const std::string& url_path) {
  if (url_path.empty() || url_path[0] != '/') return Refuse(403, "not an absolute path");
  if (url_path.size() > 1024) return Refuse(403, "a path over 1024 bytes");
  // Each segment is a plain name: no "." or "..", no hidden names (.git), no bytes a file name
  // of the page never has (control bytes, backslashes). Empty segments ("//") are skipped.
  std::string relative;
  std::size_t start = 1;
  while (start <= url_path.size()) {
    std::size_t end = url_path.find('/', start);
    if (end == std::string::npos) end = url_path.size();
    const std::string segment = url_path.substr(start, end - start);
    start = end + 1;
    if (segment.empty()) continue;
    if (segment[0] == '.') return Refuse(403, "a segment starting with '.'");
    for (const char c : segment)
      if (static_cast<unsigned char>(c) < 0x20 || c == 0x7f || c == '\\')
        return Refuse(403, "a control byte or backslash in the path");
    relative += (relative.empty() ? "" : "/") + segment;
  }
  if (relative.empty() || url_path.back() == '/')
    relative += (relative.empty() ? "" : "/") + std::string("index.html");
  const char* mime = WebMimeType(relative);
  if (!mime) return Refuse(404, "not a page file type");
  // The real path, with every symbolic link resolved, must still be inside the root.
  const std::string joined = root + "/" + relative;
  char real[PATH_MAX];
  if (!::realpath(joined.c_str(), real)) return Refuse(404, std::strerror(errno));
  const std::string resolved = real;
  const std::string inside = root == "/" ? root : root + "/";
  if (resolved.compare(0, inside.size(), inside) != 0)
    return Refuse(403, "a symbolic link leading out of the page's folder");
  struct stat st {};
  if (::stat(resolved.c_str(), &st) != 0 || !S_ISREG(st.st_mode))
    return Refuse(404, "not a regular file");
  // The type is the target's: a link named page.js that points to secret.key is not served.
  const char* target_mime = WebMimeType(resolved);
  if (!target_mime || std::strcmp(target_mime, mime) != 0)
    return Refuse(403, "a link to a file of another type");
  WebFile f;
  f.status = 200;
  f.path = resolved;
  f.mime = mime;
  return f;
}

std::string CanonicalWebRoot(const std::string& dir) {
  char real[PATH_MAX];
  if (dir.empty() || !::realpath(dir.c_str(), real))
    throw Error("serve: the web page's folder " + dir + " does not exist (" + std::strerror(errno) +
                "): run make web, or name one with --web-root");
  struct stat st {};
  if (::stat(real, &st) != 0 || !S_ISDIR(st.st_mode))
    throw Error("serve: the web page's folder " + dir + " is not a folder");
  return real;
}

}  // namespace ap::serve
