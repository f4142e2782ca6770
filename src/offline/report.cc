// The results report; see report.h.
#include "offline/report.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <limits>
#include <map>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>
#include <tuple>

#include "core/atomic_file.h"
#include "core/error.h"
#include "offline/evaluate.h"
#include "viz/plot.h"

namespace ap {

namespace fs = std::filesystem;

const std::vector<std::pair<std::string, std::string>>& ReportProtocols() {
  static const std::vector<std::pair<std::string, std::string>> p = {
      {"p1", "P1: Bandai Namco, random split of the takes"},
      {"p2", "P2: cross-dataset, trained as in P1, tested on the CMU subset"},
      {"amass-p1", "AMASS-P1: the paper's AMASS protocol 1"}};
  return p;
}

namespace {

nlohmann::json ReadJson(const fs::path& path) {
  const std::string text = ReadFile(path.string());
  try {
    return nlohmann::json::parse(text);
  } catch (const nlohmann::json::exception& e) {
    throw Error(path.string() + ": bad JSON: " + e.what());
  }
}

std::string GetString(const nlohmann::json& j, const char* key, const std::string& where,
                      bool required) {
  if (!j.contains(key)) {
    if (required) throw Error(where + ": no '" + key + "'");
    return "";
  }
  if (!j[key].is_string()) throw Error(where + ": '" + key + "' is not a string");
  return j[key].get<std::string>();
}

std::vector<ReportMethod> LoadMethods(const fs::path& path) {
  if (!fs::exists(path))
    throw Error(path.string() + ": missing (the methods' labels, kinds, budgets and commands)");
  const nlohmann::json j = ReadJson(path);
  if (!j.is_object() || !j.contains("methods") || !j["methods"].is_array() || j["methods"].empty())
    throw Error(path.string() + ": no 'methods' (a non-empty array)");
  std::vector<ReportMethod> methods;
  std::set<std::string> names;
  for (std::size_t i = 0; i < j["methods"].size(); ++i) {
    const nlohmann::json& e = j["methods"][i];
    const std::string where = path.string() + ": methods[" + std::to_string(i) + "]";
    if (!e.is_object()) throw Error(where + ": not an object");
    ReportMethod m;
    m.name = GetString(e, "name", where, true);
    m.label = GetString(e, "label", where, true);
    m.kind = GetString(e, "kind", where, true);
    m.budget = GetString(e, "budget", where, true);
    m.train = GetString(e, "train", where, true);
    m.model = GetString(e, "model", where, true);
    m.eval = GetString(e, "eval", where, false);
    m.of = GetString(e, "of", where, false);
    m.claim = GetString(e, "claim", where, false);
    if (e.contains("inputs")) {
      if (!e["inputs"].is_number_integer() || (e["inputs"] != 3 && e["inputs"] != 4))
        throw Error(where + ": 'inputs' must be 3 or 4");
      m.inputs = e["inputs"].get<int>();
    }
    if (m.name.empty() || m.name.find('/') != std::string::npos)
      throw Error(where + ": bad name '" + m.name + "'");
    if (m.kind != "ours" && m.kind != "baseline" && m.kind != "ablation")
      throw Error(where + ": kind '" + m.kind + "' is not ours, baseline or ablation");
    if (!names.insert(m.name).second) throw Error(where + ": '" + m.name + "' is listed twice");
    methods.push_back(m);
  }
  for (const ReportMethod& m : methods)
    if (!m.of.empty() && !names.count(m.of))
      throw Error(path.string() + ": '" + m.name + "' is of '" + m.of + "', which is not listed");
  return methods;
}

ErrorTrace ParseTrace(const nlohmann::json& t, const std::string& where) {
  ErrorTrace r;
  if (!t.is_object()) throw Error(where + ": not an object");
  r.name = GetString(t, "name", where, true);
  if (!t.contains("fps") || !t["fps"].is_number() || !(t["fps"].get<double>() > 0))
    throw Error(where + ": no 'fps' (a positive number)");
  r.fps = t["fps"].get<double>();
  for (auto [key, out] : {std::pair{"mpjpe_cm", &r.mpjpe_cm}, std::pair{"hpe_cm", &r.hpe_cm}}) {
    if (!t.contains(key) || !t[key].is_array())
      throw Error(where + ": no '" + key + "' (an array of numbers)");
    for (const auto& v : t[key]) {
      if (!v.is_number()) throw Error(where + ": '" + key + "' holds a non-number");
      out->push_back(v.get<double>());
    }
  }
  if (r.mpjpe_cm.size() != r.hpe_cm.size())
    throw Error(where + ": 'mpjpe_cm' and 'hpe_cm' differ in length");
  return r;
}

ReportPass ParsePass(const nlohmann::json& j, const std::string& key, const std::string& where) {
  ReportPass p;
  p.mean = MetricsFromJson(j, where);
  if (!j.contains("n_sequences") || !j["n_sequences"].is_number_unsigned())
    throw Error(where + ": no 'n_sequences' (a count)");
  const std::size_t n_sequences = j["n_sequences"].get<std::size_t>();
  if (!j.contains("per_sequence") || !j["per_sequence"].is_array())
    throw Error(where + ": no 'per_sequence' (an array of each take's metrics, as avatarposer " +
                "eval --json writes it)");
  std::size_t frames = 0;
  for (std::size_t i = 0; i < j["per_sequence"].size(); ++i) {
    const nlohmann::json& e = j["per_sequence"][i];
    std::string entry = where + ": per_sequence[" + std::to_string(i) + "]";
    if (e.is_object() && e.contains("name") && e["name"].is_string())
      entry += " (" + e["name"].get<std::string>() + ")";
    SequenceMetrics take = MetricsFromJson(e, entry);
    take.name = GetString(e, "name", entry, true);
    if (take.name.empty()) throw Error(entry + ": empty 'name'");
    frames += take.frames;
    p.takes.push_back(std::move(take));
  }
  if (p.takes.size() != n_sequences || frames != p.mean.frames)
    throw Error(where + ": 'per_sequence' holds " + std::to_string(p.takes.size()) + " takes of " +
                std::to_string(frames) + " frames, but 'n_sequences' and 'n_frames' are " +
                std::to_string(n_sequences) + " and " + std::to_string(p.mean.frames));
  p.ik = key == "no_ik" ? "off" : GetString(j, "ik", where, false);
  if (p.ik.empty()) p.ik = "on";
  p.per_joint = j.contains("per_joint_mpjpe_cm");
  if (j.contains("trace")) p.trace = ParseTrace(j["trace"], where + ": trace");
  return p;
}

ReportEntry LoadEntry(const fs::path& path, const ReportMethod& m, const std::string& protocol) {
  if (!fs::exists(path))
    throw Error(path.string() + ": missing (no " + protocol + " results of method '" + m.name +
                "'; run scripts/results.sh)");
  const nlohmann::json j = ReadJson(path);
  if (!j.is_object()) throw Error(path.string() + ": not a JSON object");
  ReportEntry e;
  e.model = GetString(j, "model", path.string(), false);
  e.data = GetString(j, "data", path.string(), false);
  if (j.contains("ik")) e.ik = ParsePass(j["ik"], "ik", path.string() + ": ik");
  if (j.contains("no_ik")) e.no_ik = ParsePass(j["no_ik"], "no_ik", path.string() + ": no_ik");
  if (!e.ik && !e.no_ik)
    throw Error(path.string() +
                ": neither 'ik' nor 'no_ik' results (from avatarposer eval --json)");
  return e;
}

}  // namespace

ReportData LoadReportData(const std::string& dir) {
  if (!fs::is_directory(dir))
    throw Error(dir + ": no such results folder (scripts/results.sh makes it)");
  ReportData d;
  d.methods = LoadMethods(fs::path(dir) / "methods.json");
  std::set<std::string> present;
  for (const auto& e : fs::directory_iterator(dir)) {
    if (!e.is_directory()) continue;
    const std::string name = e.path().filename().string();
    const auto& known = ReportProtocols();
    if (std::none_of(known.begin(), known.end(), [&](const auto& k) { return k.first == name; }))
      throw Error(e.path().string() + ": unknown protocol '" + name +
                  "' (known: p1, p2, amass-p1)");
    present.insert(name);
  }
  if (present.empty())
    throw Error(dir + ": no protocol folder (p1, p2 or amass-p1, each holding <method>.json)");
  for (const auto& [name, title] : ReportProtocols()) {
    if (!present.count(name)) continue;
    ReportProtocol p;
    p.name = name;
    std::string first;                   // the file the others must agree with
    std::vector<SequenceMetrics> takes;  // its takes
    std::size_t frames = 0;
    for (const ReportMethod& m : d.methods) {
      const fs::path path = fs::path(dir) / name / (m.name + ".json");
      p.entries.push_back(LoadEntry(path, m, name));
      for (const auto* pass : {&p.entries.back().ik, &p.entries.back().no_ik}) {
        if (!*pass) continue;
        const std::vector<SequenceMetrics>& t = (*pass)->takes;
        if (first.empty()) {
          first = path.string();
          takes = t;
          frames = (*pass)->mean.frames;
          continue;
        }
        if (t.size() != takes.size() || (*pass)->mean.frames != frames)
          throw Error(path.string() + ": " + std::to_string(t.size()) + " sequences, " +
                      std::to_string((*pass)->mean.frames) + " frames, but " + first + " has " +
                      std::to_string(takes.size()) + " and " + std::to_string(frames) +
                      ": not the same test set");
        for (std::size_t k = 0; k < t.size(); ++k)
          if (t[k].name != takes[k].name || t[k].frames != takes[k].frames)
            throw Error(path.string() + ": per_sequence[" + std::to_string(k) + "] is " +
                        t[k].name + " (" + std::to_string(t[k].frames) + " frames), but " + first +
                        " has " + takes[k].name + " (" + std::to_string(takes[k].frames) +
                        " frames): not the same test set");
      }
    }
    d.protocols.push_back(std::move(p));
  }
  return d;
}

std::string TakeSource(const std::string& take) {
  const std::size_t slash = take.find('/');
  return slash == std::string::npos ? "" : take.substr(0, slash);
}

std::vector<ReportSource> SourceMeans(const std::vector<SequenceMetrics>& takes) {
  std::map<std::string, std::vector<SequenceMetrics>> by_source;
  for (const SequenceMetrics& t : takes) by_source[TakeSource(t.name)].push_back(t);
  std::vector<ReportSource> sources;
  for (const auto& [name, of_source] : by_source)
    sources.push_back({name, of_source.size(), AverageMetrics(of_source)});
  return sources;
}

namespace {

const char* const kJointShort[22] = {"PELV", "LHIP", "RHIP", "SPN1", "LKNE", "RKNE", "SPN2", "LANK",
                                     "RANK", "SPN3", "LFOO", "RFOO", "NECK", "LCOL", "RCOL", "HEAD",
                                     "LSHO", "RSHO", "LELB", "RELB", "LWRI", "RWRI"};

std::string Upper(std::string s) {
  for (char& c : s) c = static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
  return s;
}

// Indices of the methods the plots show: kinds ours and baseline.
std::vector<std::size_t> MainMethods(const ReportData& d) {
  std::vector<std::size_t> v;
  for (std::size_t i = 0; i < d.methods.size(); ++i)
    if (d.methods[i].kind != "ablation") v.push_back(i);
  return v;
}

// `bottom` under `top` (same width).
Image Stack(const Image& top, const Image& bottom) {
  Image out(top.width, top.height + bottom.height);
  std::copy(top.pixels.begin(), top.pixels.end(), out.pixels.begin());
  std::copy(bottom.pixels.begin(), bottom.pixels.end(),
            out.pixels.begin() + static_cast<std::ptrdiff_t>(top.pixels.size()));
  return out;
}

}  // namespace

std::vector<ReportPlot> MakeReportPlots(const ReportData& d) {
  std::vector<ReportPlot> plots;
  const std::vector<std::size_t> main = MainMethods(d);
  for (const ReportProtocol& p : d.protocols) {
    const std::string P = Upper(p.name);
    std::vector<ChartSeries> bars;
    for (std::size_t i : main) {
      const ReportPass& pass = p.entries[i].primary();
      if (!pass.per_joint) continue;
      ChartSeries s{d.methods[i].label, PaletteColor(static_cast<int>(bars.size())), {}, {}};
      s.y.assign(pass.mean.joint_pe_cm.begin(), pass.mean.joint_pe_cm.end());
      bars.push_back(s);
    }
    if (!bars.empty()) {
      ChartOptions o;
      o.width = 1400;
      o.height = 520;
      o.title = P + ": MPJPE OF EACH JOINT";
      o.y_label = "CM";
      plots.push_back({p.name, "results-" + p.name + "-joints.png",
                       "Per-joint MPJPE on " + P +
                           " (with IK where the method has both; L/R = left/right, SPN = spine, "
                           "COL = collar, FOO = foot, WRI = wrist)",
                       BarChart({std::begin(kJointShort), std::end(kJointShort)}, bars, o)});
    }
    std::string take;
    std::vector<ChartSeries> mpjpe, hpe;
    for (std::size_t i : main) {
      const ReportPass& pass = p.entries[i].primary();
      if (!pass.trace || pass.trace->mpjpe_cm.empty()) continue;
      if (take.empty()) take = pass.trace->name;
      if (pass.trace->name != take) continue;
      ChartSeries s{d.methods[i].label, PaletteColor(static_cast<int>(mpjpe.size())), {}, {}};
      for (std::size_t f = 0; f < pass.trace->mpjpe_cm.size(); ++f)
        s.x.push_back(static_cast<double>(f) / pass.trace->fps);
      s.y = pass.trace->mpjpe_cm;
      mpjpe.push_back(s);
      s.y = pass.trace->hpe_cm;
      hpe.push_back(s);
    }
    if (!mpjpe.empty()) {
      ChartOptions o;
      o.width = 1400;
      o.height = 420;
      o.title = P + ": MPJPE OVER TIME ON " + Upper(take);
      o.y_label = "MPJPE (CM)";
      const Image top = LineChart(mpjpe, o);
      o.title = P + ": H-PE (HANDS) OVER TIME";
      o.y_label = "H-PE (CM)";
      o.x_label = "TIME (S)";
      plots.push_back({p.name, "results-" + p.name + "-trace.png",
                       "MPJPE and H-PE frame by frame on the take " + take + " (" + P + ")",
                       Stack(top, LineChart(hpe, o))});
    }
  }
  return plots;
}

namespace {

std::string Fmt(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.2f", v);
  return buf;
}

std::string Cell(std::string s) {  // a Markdown table cell: no pipes, no line breaks
  std::string out;
  for (char c : s) {
    if (c == '|')
      out += "\\|";
    else if (c == '\n')
      out += ' ';
    else
      out += c;
  }
  return out;
}

struct Column {
  const char* head;
  double SequenceMetrics::*member;
  bool per_source;  // also in the per-source table
};
const Column kColumns[] = {
    {"MPJRE (deg)", &SequenceMetrics::mpjre_deg, false},
    {"MPJPE (cm)", &SequenceMetrics::mpjpe_cm, true},
    {"MPJVE (cm/s)", &SequenceMetrics::mpjve_cms, true},
    {"Jitter (10^2 m/s^3)", &SequenceMetrics::jitter, false},
    {"H-PE (cm)", &SequenceMetrics::hpe_cm, false},
    {"U-PE (cm)", &SequenceMetrics::upe_cm, false},
    {"L-PE (cm)", &SequenceMetrics::lpe_cm, true},
    {"Root-PE (cm)", &SequenceMetrics::rootpe_cm, false},
    {"Foot skating (cm/s)", &SequenceMetrics::foot_skate_cms, true},
    {"Floor penetration (cm)", &SequenceMetrics::floor_penetration_cm, true}};

// A row of a method table: one pass of one method.
struct Row {
  std::size_t method;
  const ReportPass* pass;
};

// Every method's passes, with IK first.
std::vector<Row> Rows(const ReportData& d, const ReportProtocol& p) {
  std::vector<Row> rows;
  for (std::size_t i = 0; i < d.methods.size(); ++i)
    for (const auto* pass : {&p.entries[i].ik, &p.entries[i].no_ik})
      if (*pass) rows.push_back({i, &**pass});
  return rows;
}

// A column of a method table: its head and one value per row. The best is the lowest value, or
// the closest to `target` where there is one.
struct TableColumn {
  std::string head;
  std::vector<double> values;
  std::optional<double> target;
};

// Method, kind and IK, then the columns; the best of each column in bold, among the methods that
// read three trackers (the others are not ranked).
std::string MethodTable(const ReportData& d, const std::vector<Row>& rows,
                        const std::vector<TableColumn>& columns) {
  const auto score = [](const TableColumn& c, double v) {
    return c.target ? std::abs(v - *c.target) : v;
  };
  std::vector<double> best(columns.size(), std::numeric_limits<double>::infinity());
  for (std::size_t c = 0; c < columns.size(); ++c)
    for (std::size_t r = 0; r < rows.size(); ++r)
      if (d.methods[rows[r].method].inputs == 3)
        best[c] = std::min(best[c], score(columns[c], columns[c].values[r]));
  std::ostringstream o;
  o << "| Method | Kind | IK |";
  for (const TableColumn& c : columns) o << " " << Cell(c.head) << " |";
  o << "\n|---|---|---|";
  for (std::size_t c = 0; c < columns.size(); ++c) o << "---:|";
  o << "\n";
  for (std::size_t r = 0; r < rows.size(); ++r) {
    const ReportMethod& m = d.methods[rows[r].method];
    o << "| " << Cell(m.label) << " | " << m.kind << " | " << Cell(rows[r].pass->ik) << " |";
    for (std::size_t c = 0; c < columns.size(); ++c) {
      const double v = columns[c].values[r];
      const bool is_best =
          Fmt(score(columns[c], v)) == Fmt(best[c]) && rows.size() > 1 && m.inputs == 3;
      o << " " << (is_best ? "**" + Fmt(v) + "**" : Fmt(v)) << " |";
    }
    o << "\n";
  }
  return o.str();
}

std::string Table(const ReportData& d, const ReportProtocol& p, double jitter_gt) {
  const std::vector<Row> rows = Rows(d, p);
  std::vector<TableColumn> columns;
  for (const Column& c : kColumns) {
    TableColumn t{c.head, {}, std::nullopt};
    if (c.member == &SequenceMetrics::jitter) t.target = jitter_gt;  // the closest is best
    for (const Row& r : rows) t.values.push_back(r.pass->mean.*c.member);
    columns.push_back(std::move(t));
  }
  return MethodTable(d, rows, columns);
}

// The per-source columns of kColumns, each per source, after a line naming the sources; "" when
// the takes come from one source.
std::string SourceTable(const ReportData& d, const ReportProtocol& p) {
  const std::vector<ReportSource> sources = SourceMeans(p.entries.front().primary().takes);
  if (sources.size() < 2) return "";
  const std::vector<Row> rows = Rows(d, p);
  std::vector<std::vector<ReportSource>> means;  // per row: its pass's SourceMeans
  for (const Row& r : rows) means.push_back(SourceMeans(r.pass->takes));
  std::vector<TableColumn> columns;
  for (const Column& c : kColumns) {
    if (!c.per_source) continue;
    for (std::size_t s = 0; s < sources.size(); ++s) {
      TableColumn t{sources[s].name + " " + c.head, {}, std::nullopt};
      for (const std::vector<ReportSource>& m : means) t.values.push_back(m[s].mean.*c.member);
      columns.push_back(std::move(t));
    }
  }
  std::ostringstream o;
  o << "Per source (the first folder of the take names), each averaged over its own takes: ";
  for (std::size_t s = 0; s < sources.size(); ++s)
    o << (s ? "; " : "") << "`" << sources[s].name << "`, " << sources[s].takes
      << (sources[s].takes == 1 ? " take, " : " takes, ") << sources[s].mean.frames
      << " frames (ground truth's floor penetration "
      << Fmt(sources[s].mean.floor_penetration_gt_cm) << " cm)";
  o << ".\n\n" << MethodTable(d, rows, columns);
  return o.str();
}

std::string Holds(bool b) { return b ? "**holds**" : "**does not hold**"; }

std::string Orderings(const ReportData& d, const ReportProtocol& p) {
  std::ostringstream o;
  std::size_t ours = d.methods.size();
  for (std::size_t i = 0; i < d.methods.size() && ours == d.methods.size(); ++i)
    if (d.methods[i].kind == "ours") ours = i;
  if (ours == d.methods.size()) return "";
  const ReportMethod& om = d.methods[ours];
  const ReportEntry& oe = p.entries[ours];
  for (auto [what, member, unit] : {std::tuple{"MPJPE", &SequenceMetrics::mpjpe_cm, "cm"},
                                    std::tuple{"MPJVE", &SequenceMetrics::mpjve_cms, "cm/s"}}) {
    std::size_t best = d.methods.size();
    for (std::size_t i = 0; i < d.methods.size(); ++i)
      if (d.methods[i].kind == "baseline" &&
          (best == d.methods.size() ||
           p.entries[i].primary().mean.*member < p.entries[best].primary().mean.*member))
        best = i;
    if (best == d.methods.size()) break;
    const double a = oe.primary().mean.*member, b = p.entries[best].primary().mean.*member;
    o << "- " << om.label << " has a lower " << what << " than every baseline: " << Holds(a < b)
      << " (" << Fmt(a) << " " << unit << "; best baseline: " << d.methods[best].label << ", "
      << Fmt(b) << " " << unit << ").\n";
  }
  if (oe.ik && oe.no_ik)
    o << "- IK cuts the hand error of " << om.label << ": "
      << Holds(oe.ik->mean.hpe_cm < oe.no_ik->mean.hpe_cm) << " (H-PE "
      << Fmt(oe.no_ik->mean.hpe_cm) << " cm without IK, " << Fmt(oe.ik->mean.hpe_cm)
      << " cm with; MPJPE " << Fmt(oe.no_ik->mean.mpjpe_cm) << " and " << Fmt(oe.ik->mean.mpjpe_cm)
      << " cm).\n";
  for (std::size_t i = 0; i < d.methods.size(); ++i) {
    const ReportMethod& m = d.methods[i];
    if (m.of.empty()) continue;
    std::size_t base = 0;
    while (d.methods[base].name != m.of) ++base;
    const SequenceMetrics& a = p.entries[base].primary().mean;
    const SequenceMetrics& b = p.entries[i].primary().mean;
    std::string claim = m.claim.empty() ? m.label + " against " + d.methods[base].label : m.claim;
    claim[0] = static_cast<char>(std::toupper(static_cast<unsigned char>(claim[0])));
    o << "- " << claim;
    if (!m.claim.empty()) o << ": " << Holds(a.mpjpe_cm < b.mpjpe_cm);
    o << " (MPJPE " << Fmt(a.mpjpe_cm) << " cm for " << d.methods[base].label << ", "
      << Fmt(b.mpjpe_cm) << " cm for " << m.label << "; MPJRE " << Fmt(a.mpjre_deg) << " and "
      << Fmt(b.mpjre_deg) << " deg; MPJVE " << Fmt(a.mpjve_cms) << " and " << Fmt(b.mpjve_cms)
      << " cm/s).\n";
  }
  return o.str();
}

}  // namespace

std::string ReportMarkdown(const ReportData& d, const std::vector<ReportPlot>& plots,
                           const std::string& image_dir, const std::string& command,
                           const std::string& notes) {
  std::ostringstream o;
  o << "# Results: AvatarPoser, its baselines and its ablations\n\n"
    << "<!-- Generated; do not edit by hand. -->\n"
    << "Made by one command: `" << command
    << "`. Every method is scored on the same test sets with the metrics of "
       "`../shared/data/PROTOCOLS.md`, each test take replayed as a live stream through the "
       "runtime pipeline (growing windows at the start, no look-ahead, the body placed under "
       "the tracked head), averaged over takes. IK `analytic` pulls the arms onto the tracked "
       "wrists, and a four-input method's body onto its tracked pelvis (`docs/ik.md`); `off` is "
       "the method's pose alone. Best of each column in bold "
       "(for Jitter: closest to the ground truth's); a method that reads more trackers than the "
       "head and both hands is listed but not ranked. Where a protocol's test takes come from more "
       "than one source (the first folder of their names), a second table gives MPJPE, MPJVE, "
       "L-PE, foot skating and floor penetration per source, each averaged over that source's "
       "takes, best in bold the same way. Budgets and commands are at the end.\n";
  const std::string dir = image_dir.empty() ? "" : image_dir + "/";
  for (const ReportProtocol& p : d.protocols) {
    std::string title;
    for (const auto& [name, t] : ReportProtocols())
      if (name == p.name) title = t;
    const ReportPass& any = p.entries.front().primary();
    o << "\n## " << title << "\n\n"
      << any.takes.size() << " test takes, " << any.mean.frames << " frames";
    if (!p.entries.front().data.empty()) o << ", `" << p.entries.front().data << "`";
    o << ". Ground truth's jitter: " << Fmt(any.mean.jitter_gt)
      << "; its floor penetration: " << Fmt(any.mean.floor_penetration_gt_cm) << " cm.\n\n"
      << Table(d, p, any.mean.jitter_gt);
    const std::string by_source = SourceTable(d, p);
    if (!by_source.empty()) o << "\n" << by_source;
    const std::string orderings = Orderings(d, p);
    if (!orderings.empty()) o << "\nThe paper's orderings on these data:\n\n" << orderings;
    for (const ReportPlot& plot : plots)
      if (plot.protocol == p.name)
        o << "\n![" << plot.file << "](" << dir << plot.file << ")\n\n*" << plot.caption << ".*\n";
  }
  if (!notes.empty()) o << "\n## Discussion\n\n" << notes << (notes.back() == '\n' ? "" : "\n");
  o << "\n## Budgets, commands and model files\n\n"
    << "| Method | Kind | Training budget | Model file |\n|---|---|---|---|\n";
  for (const ReportMethod& m : d.methods)
    o << "| " << Cell(m.label) << " | " << m.kind << " | " << Cell(m.budget) << " | "
      << (m.model.empty() ? "none" : "`" + Cell(m.model) + "`") << " |\n";
  o << "\n```sh\n";
  for (const ReportMethod& m : d.methods) {
    o << "# " << m.label << "\n";
    if (!m.train.empty()) o << m.train << "\n";
    if (!m.eval.empty()) o << m.eval << "\n";
  }
  o << "```\n";
  return o.str();
}

std::vector<std::string> WriteReport(const ReportOptions& options) {
  if (options.out.empty()) throw Error("report: no output file");
  const ReportData data = LoadReportData(options.results_dir);
  const std::vector<ReportPlot> plots = MakeReportPlots(data);
  const fs::path out(options.out);
  const fs::path page_dir = out.has_parent_path() ? out.parent_path() : fs::path(".");
  const fs::path images =
      options.images_dir.empty() ? page_dir / "images" : fs::path(options.images_dir);
  std::vector<std::string> written;
  std::error_code ec;
  if (!plots.empty() && !fs::create_directories(images, ec) && ec)
    throw Error(images.string() + ": cannot create the images folder: " + ec.message());
  for (const ReportPlot& p : plots) {
    const std::string path = (images / p.file).string();
    WritePng(path, p.image);
    written.push_back(path);
  }
  const std::string command =
      options.command.empty()
          ? "avatarposer report --results " + options.results_dir + " --out " + options.out
          : options.command;
  const fs::path rel = fs::absolute(images).lexically_normal().lexically_relative(
      fs::absolute(page_dir).lexically_normal());
  std::string notes;
  if (!options.notes.empty()) notes = ReadFile(options.notes, "notes file");
  WriteFileAtomic(options.out, ReportMarkdown(data, plots, rel.generic_string(), command, notes));
  written.push_back(options.out);
  return written;
}

}  // namespace ap
