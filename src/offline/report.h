// The comparison tables of docs/results.md (`avatarposer report`, run by scripts/results.sh):
// reads every method's evaluation JSON on every protocol (DIR/<protocol>/<method>.json, written
// by `avatarposer eval --json`) and the methods' descriptions (DIR/methods.json), and writes one
// Markdown table per protocol (and, where its takes come from more than one source, a table of
// the main metrics per source), checks of the paper's orderings, the budgets and commands, and
// PNG plots the page embeds (per-joint MPJPE bars, error over time on one take).
//
// methods.json: {"methods": [{"name": "avatarposer", "label": "AvatarPoser", "kind": "ours",
//   "budget": "400 iterations, batch 128", "train": "avatarposer train ...", "model":
//   "models/table/avatarposer.safetensors", "eval": "avatarposer eval ...",
//   "of": "avatarposer", "claim": "the Stabilizer helps"}, ...]}
// name, label, kind (ours, baseline or ablation), budget, train and model are required (train and
// model may be ""); eval, of and claim (ablations: the method it changes, the claim it tests)
// are optional. Rows follow this order.
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "offline/metrics.h"
#include "viz/render.h"

namespace ap {

struct ReportMethod {
  std::string name;   // its results are DIR/<protocol>/<name>.json
  std::string label;  // row label
  std::string kind;   // "ours", "baseline" or "ablation"
  std::string budget, train, model, eval;
  std::string of, claim;
  // Trackers the method reads (3: head and hands). A method that reads more (the four-input
  // model's pelvis tracker) is listed but not ranked: its rows compete for no bold cell.
  int inputs = 3;
};

// One pass of an eval JSON ("no_ik" or "ik").
struct ReportPass {
  SequenceMetrics mean;
  std::vector<SequenceMetrics> takes;  // its "per_sequence": each take's metrics and name
  std::string ik;                      // "off" or the IK method
  bool per_joint = false;              // the JSON had per_joint_mpjpe_cm
  std::optional<ErrorTrace> trace;
};

struct ReportEntry {
  std::optional<ReportPass> ik, no_ik;
  std::string model, data;  // as eval recorded them
  // The pass the orderings and plots use: with IK when there is one.
  const ReportPass& primary() const { return ik ? *ik : *no_ik; }
};

struct ReportProtocol {
  std::string name;                  // "p1", "p2" or "amass-p1"
  std::vector<ReportEntry> entries;  // one per method, in the methods' order
};

struct ReportData {
  std::vector<ReportMethod> methods;
  std::vector<ReportProtocol> protocols;  // those present, in the order p1, p2, amass-p1
};

// The known protocols and their headings.
const std::vector<std::pair<std::string, std::string>>& ReportProtocols();

// Reads DIR. Throws ap::Error naming the file for: a missing DIR, methods.json or result file,
// bad JSON, a missing key, an unknown method kind or protocol folder, no protocol folder, a
// missing or malformed "per_sequence" (naming the entry; its takes must add up to the pass's
// n_sequences and n_frames), and results of one protocol that are not on the same test set
// (other takes, or takes of other lengths).
ReportData LoadReportData(const std::string& dir);

// The source of a take: the first folder of its name ("salsa" for "salsa/01.bvh"; "" when the
// name has none).
std::string TakeSource(const std::string& take);

struct ReportSource {
  std::string name;  // TakeSource of its takes
  std::size_t takes = 0;
  SequenceMetrics mean;  // over its takes, each counting once as in the pass's mean; frames: total
};
// The sources of `takes` in name order, each with the mean of its takes (AverageMetrics, the
// rule of the pass's mean: for a single source it is the pass's mean).
std::vector<ReportSource> SourceMeans(const std::vector<SequenceMetrics>& takes);

struct ReportPlot {
  std::string protocol, file, caption;  // file: a name inside the images folder
  Image image;
};
// Per protocol: per-joint MPJPE bars of the methods of kind ours and baseline that have
// per-joint errors, and MPJPE and H-PE over time on the take their traces share (when any).
std::vector<ReportPlot> MakeReportPlots(const ReportData& data);

// The page. image_dir: the images' folder relative to the page; command: what made it; notes:
// hand-written Markdown appended as the "Discussion" section ("" for none).
std::string ReportMarkdown(const ReportData& data, const std::vector<ReportPlot>& plots,
                           const std::string& image_dir, const std::string& command,
                           const std::string& notes = "");

struct ReportOptions {
  std::string results_dir, out;
  std::string images_dir;  // "": the folder "images" next to `out`
  std::string command;     // quoted at the top of the page
  std::string notes;       // a Markdown file appended as the discussion ("": none)
};
// Loads, plots and writes the page and its PNGs, each atomically; returns the paths written.
std::vector<std::string> WriteReport(const ReportOptions& options);

}  // namespace ap
