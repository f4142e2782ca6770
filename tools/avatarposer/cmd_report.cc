// avatarposer report: docs/results.md from the evaluation JSON of every method and protocol
// (see offline/report.h; scripts/results.sh makes the inputs and runs it).
#include <cstdio>

#include "command.h"
#include "offline/report.h"

namespace {
ap::tool::Registration reg(
    "report", "Write the results page (tables per protocol, plots) from eval JSON files",
    [](CLI::App& app) {
      auto o = std::make_shared<ap::ReportOptions>();
      app.add_option("--results", o->results_dir,
                     "folder with methods.json and <protocol>/<method>.json (p1, p2, amass-p1)")
          ->required();
      app.add_option("--out", o->out, "the Markdown page to write")->required();
      app.add_option("--images", o->images_dir,
                     "folder for the PNG plots (default: images/ next to --out)");
      app.add_option("--command", o->command, "the command to name at the top of the page");
      app.add_option("--notes", o->notes,
                     "a hand-written Markdown file appended as the discussion section");
      app.footer(
          "Example:\n"
          "  avatarposer report --results results --out docs/results.md\n"
          "scripts/results.sh trains and evaluates every method, then runs this.");
      return [o] {
        for (const std::string& path : ap::WriteReport(*o)) std::printf("wrote %s\n", path.c_str());
        return 0;
      };
    });
}  // namespace
