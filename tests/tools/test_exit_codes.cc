// The command line's exit codes, for every subcommand (README, "The command line"): 2 for usage
// (an unknown flag named first, a bad or missing value), 1 for a bad input file (missing: the
// message names it) or a failure. Bad values are refused before any model is loaded.
#include <gtest/gtest.h>

#include <string>

#include "../run_command.h"

namespace {

// `avatarposer args`, its stdout and stderr together in output.
ap::test::CommandResult Run(const std::string& args) {
  return ap::test::RunCommand(std::string("'") + AP_BIN_DIR + "/avatarposer' " + args + " 2>&1");
}

struct Case {
  const char* args;
  int status;
  const char* says;  // a part of the message
};

void Check(const Case& c) {
  const ap::test::CommandResult r = Run(c.args);
  EXPECT_EQ(r.exit_code, c.status) << c.args << "\n" << r.output;
  EXPECT_NE(r.output.find(c.says), std::string::npos) << c.args << "\n" << r.output;
}

TEST(ExitCodes, AnUnknownFlagIsAUsageErrorNamedFirst) {
  for (const char* sub : {"convert", "eval", "export", "inspect", "prepare", "render", "report",
                          "retarget", "run", "seal", "serve", "smooth", "train", "view"}) {
    const std::string args = std::string(sub) + " --bogus";
    Check({args.c_str(), 2, "--bogus"});
  }
  Check({"nonsense", 2, "nonsense"});
  // Usage lines name the tool, not the path it was started by.
  Check({"seal --help", 0, "Usage: avatarposer seal [OPTIONS] model"});
}

TEST(ExitCodes, ABadValueIsAUsageError) {
  const Case cases[] = {
      {"inspect /nope.bvh --fps -3", 2, "--fps: Value -3 not in range [0.001 - 100000]"},
      {"run --input /nope.csv --out /tmp/x.bvh --ik maybe", 2, "--ik must be on, off, adam or lm"},
      {"run --input /nope.csv --out /tmp/x.bvh --method magic", 2, "--method: magic not in"},
      {"eval --model /nope --data /nope.apds --ik maybe", 2, "--ik must be both"},
      {"eval --data /nope.apds --method magic", 2, "--method: magic not in"},
      {"serve --method magic", 2, "--method: magic not in"},
      {"run --input /nope.csv --out /tmp/x.bvh --png /tmp/x.png", 2, "--png needs a BVH input"},
      {"view /nope.gltf --gt /nope.bvh --out /tmp/x.html", 2, "--gt does not go with a .gltf"},
      {"serve --vrchat nohostport --duration 0.1", 2, "--vrchat: 'nohostport' is not HOST:PORT"},
      {"serve --arm-span 1.7 --duration 0.1", 2, "--arm-span needs --height"},
      {"serve --floor sideways --duration 0.1", 2, "--floor must be on, plant or off"},
      {"serve --tpose 100 --duration 0.1", 2, "not in range [0 - 60]"},
      {"convert /nope.bvh /tmp/x.npz --pose-columns 70", 2, "--pose-columns"},
      {"render --rest /tmp/x.png --views sideways", 2, "--views: unknown view 'sideways'"},
  };
  for (const Case& c : cases) Check(c);
}

TEST(ExitCodes, AMissingInputFileIsABadInputNamedInTheMessage) {
  const Case cases[] = {
      {"inspect /nope/a.bvh", 1, "/nope/a.bvh"},
      {"retarget /nope/a.bvh /tmp/x.bvh", 1, "/nope/a.bvh"},
      {"render /nope/a.bvh /tmp/x.png", 1, "/nope/a.bvh"},
      {"convert /nope/a.bvh /tmp/x.glb", 1, "/nope/a.bvh"},
      {"run --input /nope/a.csv --out /tmp/x.bvh", 1, "/nope/a.csv"},
      {"eval --model /nope/m.safetensors --data /nope/d.apds", 1, "/nope/"},
      {"view /nope/a.bvh --out /tmp/x.html", 1, "/nope/a.bvh"},
      {"serve --calibration /nope/c.json --duration 0.1", 1, "/nope/c.json"},
      {"prepare /nope/a.bvh --out /tmp/x.apds", 1, "/nope/a.bvh"},
      {"smooth --model /nope/m.safetensors --data /nope/d.apds --out /tmp/x.safetensors", 1,
       "/nope/m.safetensors"},
      {"seal /nope/m.safetensors", 1, "/nope/m.safetensors"},
      {"report --results /nope/results --out /tmp/x.md", 1, "/nope/results"},
  };
  for (const Case& c : cases) Check(c);
  // export runs in the trainer binary (not built with NO_TORCH=1, which is said instead).
  const bool trainer = ::access(AP_BIN_DIR "/avatarposer-train", X_OK) == 0;
  Check({"export --checkpoint /nope/checkpoint --out /tmp/x.safetensors", 1,
         trainer ? "/nope/checkpoint" : "trainer"});
}

}  // namespace
