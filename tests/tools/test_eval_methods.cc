// avatarposer eval --method ik-only | knn end to end on a prepared Debian CMU take: the JSON
// names the method, KNN with the take itself as database (stride 1, k = 1) scores zero, and
// missing or bad method options exit with status 1 and a message; --smoothing per body part is
// the filter the JSON names; PATH#train / PATH#val pick the trainer's split of the takes;
// --precision f32 | bf16 | int8 score alike, and seal --precision sets a file's default.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "../file_fixtures.h"
#include "../run_command.h"

namespace {

const char* kTake = "/usr/share/assimp/models/BVH/01_03.bvh";

using Result = ap::test::CommandResult;

// Files of this process (CTest runs each test of this suite in its own process, in parallel).
std::string Unique(const std::string& name) { return ap::test::ScratchDir() / name; }

Result Tool(const std::string& args) {
  return ap::test::RunCommand(std::string("'") + AP_BIN_DIR + "/avatarposer' " + args);
}

class EvalMethods : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    if (!std::filesystem::exists(kTake)) return;
    data_ = Unique("eval_methods.apds");
    const Result r = Tool(std::string("prepare ") + kTake + " --out '" + data_ + "'");
    ASSERT_EQ(r.exit_code, 0) << r.error;
  }
  void SetUp() override {
    if (data_.empty()) GTEST_SKIP() << kTake << " is missing (apt-get install assimp-testmodels)";
  }
  static std::string data_;
};
std::string EvalMethods::data_;

TEST_F(EvalMethods, IkOnlyScoresTheTakeWithoutAModel) {
  const std::string json = Unique("eval_ik_only.json");
  const Result r = Tool("eval --method ik-only --data '" + data_ + "' --json '" + json + "'");
  ASSERT_EQ(r.exit_code, 0) << r.error;
  const auto j = nlohmann::json::parse(ap::test::Slurp(json));
  EXPECT_EQ(j["method"], "ik-only");
  // The arm IK puts the hands on the trackers; the rest of the body is a guess.
  EXPECT_LT(j["ik"]["hpe_cm"].get<double>(), 2.0);
  EXPECT_GT(j["no_ik"]["mpjpe_cm"].get<double>(), 2.0);
  EXPECT_EQ(j["ik"]["smoothing"], "off");  // the method names no filter
}

TEST_F(EvalMethods, SmoothingPerBodyPartIsTheFilterThatRan) {
  const std::string json = Unique("eval_smoothing.json");
  const Result r = Tool("eval --method ik-only --smoothing '24,0,1;legs=8,0,1' --data '" + data_ +
                        "' --json '" + json + "'");
  ASSERT_EQ(r.exit_code, 0) << r.error;
  const auto j = nlohmann::json::parse(ap::test::Slurp(json));
  EXPECT_EQ(j["ik"]["smoothing"], "trunk=24,0,1;legs=8,0,1;arms=24,0,1");
  EXPECT_EQ(j["no_ik"]["smoothing"], "trunk=24,0,1;legs=8,0,1;arms=24,0,1");
}

TEST_F(EvalMethods, KnnWithTheTakeAsItsDatabaseFindsEveryFrame) {
  const std::string json = Unique("eval_knn.json");
  const Result r =
      Tool("eval --method knn --knn-data '" + data_ +
           "' --knn-stride 1 --knn-k 1 --ik off --data '" + data_ + "' --json '" + json + "'");
  ASSERT_EQ(r.exit_code, 0) << r.error;
  const auto j = nlohmann::json::parse(ap::test::Slurp(json));
  EXPECT_EQ(j["method"], "knn");
  EXPECT_EQ(j["knn_k"], 1);
  EXPECT_LT(j["no_ik"]["mpjpe_cm"].get<double>(), 1e-3);
  EXPECT_LT(j["no_ik"]["mpjre_deg"].get<double>(), 1e-2);
}

TEST_F(EvalMethods, MissingOrBadOptionsAreErrors) {
  const std::string d = " --data '" + data_ + "'";
  // Usage (a missing or bad value): exit code 2.
  Result r = Tool("eval --method knn" + d);
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.error.find("--knn-data"), std::string::npos) << r.error;
  r = Tool("eval --method network --model ''" + d);  // no weights file named
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.error.find("--model"), std::string::npos) << r.error;
  r = Tool("eval --method gru" + d);
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.error.find("--method: gru not in {network,ik-only,knn}"), std::string::npos)
      << r.error;
  r = Tool("eval --method knn --knn-k 0 --knn-data '" + data_ + "'" + d);
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.error.find("--knn-k: Value 0 not in range"), std::string::npos) << r.error;
  r = Tool("eval --method knn --knn-data '" + data_ + "#test'" + d);
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.error.find("'train' or 'val'"), std::string::npos) << r.error;
  r = Tool("eval --method ik-only --smoothing 'neck=8,0'" + d);
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.error.find("--smoothing: smoothing 'neck=8,0': 'neck' is not a body part"),
            std::string::npos)
      << r.error;
  // One take: the 5% validation part is empty, which is said, not scored as zero.
  r = Tool("eval --method ik-only --data '" + data_ + "#val'");
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.error.find("no sequences to evaluate"), std::string::npos) << r.error;
}

// --precision: the network's products at each precision score the take alike (the shipped
// model), a file sealed with --precision runs at it by default, and a bad value is a usage
// error (status 2) before any model is loaded.
TEST_F(EvalMethods, PrecisionsScoreAlikeAndASealedPrecisionIsTheDefault) {
  const std::string model = std::string(AP_SOURCE_DIR) + "/models/avatarposer.safetensors";
  const std::string d = " --data '" + data_ + "' --ik on";
  double mpjpe[3] = {};
  const char* names[3] = {"f32", "bf16", "int8"};
  for (int k = 0; k < 3; ++k) {
    const std::string json = Unique(std::string("precision_") + names[k] + ".json");
    const Result r =
        Tool("eval --model '" + model + "' --precision " + names[k] + d + " --json '" + json + "'");
    ASSERT_EQ(r.exit_code, 0) << r.error;
    EXPECT_NE(r.output.find(std::string(names[k]) + " products"), std::string::npos) << r.output;
    mpjpe[k] = nlohmann::json::parse(ap::test::Slurp(json))["ik"]["mpjpe_cm"].get<double>();
  }
  EXPECT_NEAR(mpjpe[1], mpjpe[0], 0.01 * mpjpe[0]);
  EXPECT_NEAR(mpjpe[2], mpjpe[0], 0.02 * mpjpe[0]);
  const std::string sealed = Unique("sealed_int8.safetensors");
  Result r = Tool("seal '" + model + "' --out '" + sealed + "' --precision int8");
  ASSERT_EQ(r.exit_code, 0) << r.error;
  r = Tool("eval --model '" + sealed + "'" + d);
  ASSERT_EQ(r.exit_code, 0) << r.error;
  // int8 where this CPU has VNNI, else the file's precision is not fast here: float32.
  EXPECT_TRUE(r.output.find("int8 products") != std::string::npos ||
              r.output.find("f32 products") != std::string::npos)
      << r.output;
  r = Tool("eval --model '" + model + "' --precision fp8" + d);
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.error.find("--precision"), std::string::npos) << r.error;
  r = Tool("seal '" + model + "' --out '" + sealed + "' --precision fp16");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.error.find("--precision"), std::string::npos) << r.error;
}

// --floor plant: the shipped model's feet slide less on a real take than with --floor on, they
// stay out of the floor, and a value it does not know is an error naming the flag.
TEST_F(EvalMethods, PlantedFeetSlideLess) {
  const std::string model = std::string(AP_SOURCE_DIR) + "/models/avatarposer.safetensors";
  double skate[2] = {}, floor[2] = {};
  const char* modes[2] = {"on", "plant"};
  for (int k = 0; k < 2; ++k) {
    const std::string json = Unique(std::string("floor_") + modes[k] + ".json");
    const Result r = Tool("eval --model '" + model + "' --data '" + data_ + "' --ik on --floor " +
                          modes[k] + " --json '" + json + "'");
    ASSERT_EQ(r.exit_code, 0) << r.error;
    const auto j = nlohmann::json::parse(ap::test::Slurp(json))["ik"];
    skate[k] = j["foot_skate_cms"].get<double>();
    floor[k] = j["floor_penetration_cm"].get<double>();
  }
  EXPECT_LT(skate[1], 0.95 * skate[0]) << skate[0] << " -> " << skate[1];
  EXPECT_LT(floor[1], 0.01);
  const Result r = Tool("eval --model '" + model + "' --data '" + data_ + "' --floor glue");
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.error.find("--floor must be on, plant or off"), std::string::npos) << r.error;
}

TEST_F(EvalMethods, TrainPartOfADatasetIsItsNonValidationTakes) {
  const std::string json = Unique("eval_train_part.json");
  const Result r =
      Tool("eval --method ik-only --ik off --data '" + data_ + "#train' --json '" + json + "'");
  ASSERT_EQ(r.exit_code, 0) << r.error;
  const auto j = nlohmann::json::parse(ap::test::Slurp(json));
  EXPECT_EQ(j["data"], data_ + "#train");
  EXPECT_EQ(j["no_ik"]["n_sequences"], 1);
}

}  // namespace
