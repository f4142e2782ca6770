// avatarposer onnx: writes a weights file as an ONNX graph (docs/onnx.md), the full-window
// network or, with --streaming, the one-frame step with its key/value caches. The export is
// PyTorch's: this command finds a python3 with torch and onnx and runs the Python package's
// exporter (bindings/python/avatarposer/onnx_export.py) from the package beside this program.
//   avatarposer onnx MODEL.safetensors OUT.onnx [--streaming] [--opset 15|16|17]
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include "command.h"
#include "core/error.h"

extern char** environ;

namespace {

struct Args {
  std::string model, out;
  bool streaming = false;
  int opset = 17;
};

// Runs argv (argv[0] looked up on PATH) and returns its exit status; -1 when it cannot start.
int Run(const std::vector<std::string>& args) {
  std::vector<char*> argv;
  for (const std::string& a : args) argv.push_back(const_cast<char*>(a.c_str()));
  argv.push_back(nullptr);
  pid_t pid = 0;
  if (::posix_spawnp(&pid, argv[0], nullptr, nullptr, argv.data(), environ) != 0) return -1;
  int status = 0;
  if (::waitpid(pid, &status, 0) != pid || !WIFEXITED(status)) return -1;
  return WEXITSTATUS(status);
}

// The interpreter: $AVATARPOSER_PYTHON when set, else the first of python3 on PATH and
// /usr/bin/python3 (Debian's, where python3-torch installs) that has both torch and onnx.
std::string FindPython() {
  const std::string probe =
      "import importlib.util as u, sys; sys.exit(0 if u.find_spec('torch') and "
      "u.find_spec('onnx') else 3)";
  std::vector<std::string> candidates = {"python3", "/usr/bin/python3"};
  if (const char* p = std::getenv("AVATARPOSER_PYTHON"); p && *p) candidates = {p};
  for (const std::string& py : candidates)
    if (Run({py, "-c", probe}) == 0) return py;
  throw ap::Error(
      "no python3 with PyTorch and onnx found (tried " + candidates.front() +
      (candidates.size() > 1 ? ", " + candidates.back() : std::string()) +
      "): on Debian, apt-get install python3-torch python3-onnx, or set AVATARPOSER_PYTHON");
}

ap::tool::Registration reg(
    "onnx", "Write a weights file as ONNX (full window, or --streaming: the one-frame step)",
    [](CLI::App& app) {
      auto a = std::make_shared<Args>();
      app.add_option("model", a->model, "weights file (.safetensors)")->required();
      app.add_option("out", a->out, "the ONNX file to write")->required();
      app.add_flag("--streaming", a->streaming,
                   "the one-frame step with its per-layer key/value caches as inputs and outputs "
                   "(the causal \"streaming\" variant)");
      app.add_option("--opset", a->opset, "ONNX opset: 15, 16 or 17 (default 17)")
          ->check(CLI::IsMember({15, 16, 17}));
      return [a] {
        if (!std::filesystem::is_regular_file(a->model))
          throw ap::Error(a->model + ": no such weights file");
        const std::string python = FindPython();
        // The package beside this program: built (build/bin/../python) or installed
        // (PREFIX/bin/../lib/python3/dist-packages).
        const std::filesystem::path bin = std::filesystem::path(ap::tool::SelfPath()).parent_path();
        std::string package;
        for (const char* dir : {"../python", "../lib/python3/dist-packages"})
          if (std::filesystem::exists(bin / dir / "avatarposer" / "onnx_export.py"))
            package = std::filesystem::weakly_canonical(bin / dir).string();
        if (package.empty())
          throw ap::Error(
              "the Python package avatarposer is not beside this program (" + bin.string() +
              "/../python or ../lib/python3/dist-packages): build it (-DAP_WITH_PYTHON=ON)");
        const char* old = std::getenv("PYTHONPATH");
        ::setenv("PYTHONPATH", (package + (old && *old ? ":" + std::string(old) : "")).c_str(), 1);
        std::vector<std::string> args = {python, "-m",      "avatarposer.onnx_export", a->model,
                                         a->out, "--opset", std::to_string(a->opset)};
        if (a->streaming) args.push_back("--streaming");
        const int rc = Run(args);
        if (rc < 0) throw ap::Error("the exporter in " + python + " did not run to its end");
        return rc;
      };
    });

}  // namespace
