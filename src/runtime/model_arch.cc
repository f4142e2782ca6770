// ModelArch's variant names and its JSON, both ways driven by one table of fields; see
// model_arch.h.
#include "runtime/model_arch.h"

#include <cstdint>
#include <nlohmann/json.hpp>
#include <type_traits>
#include <variant>

#include "core/error.h"

namespace ap {

namespace {

using nlohmann::json;

struct VariantNameEntry {
  Variant variant;
  const char* name;
};
constexpr VariantNameEntry kVariantNames[] = {{Variant::kPaper, "paper"},
                                              {Variant::kStreaming, "streaming"},
                                              {Variant::kGru, "gru"},
                                              {Variant::kVae, "vae"}};

using Member = std::variant<Variant ModelArch::*, int ModelArch::*, bool ModelArch::*>;
struct Field {
  const char* key;
  Member member;
  bool in_every_file;  // false: came with the ablations and baselines (older files lack it)
};
const Field kFields[] = {
    {"variant", &ModelArch::variant, true},
    {"input_dim", &ModelArch::input_dim, true},
    {"d_model", &ModelArch::d_model, true},
    {"layers", &ModelArch::layers, true},
    {"heads", &ModelArch::heads, true},
    {"ff", &ModelArch::ff, true},
    {"stabilizer_hidden", &ModelArch::stabilizer_hidden, true},
    {"decoder_hidden", &ModelArch::decoder_hidden, true},
    {"window", &ModelArch::window, true},
    {"stabilizer", &ModelArch::stabilizer, false},
    {"predict_translation", &ModelArch::predict_translation, false},
    {"latent_dim", &ModelArch::latent_dim, false},
    {"foot_contacts", &ModelArch::foot_contacts, false},
};

constexpr std::int64_t kMaxMagnitude = std::int64_t{1} << 30;

void Read(const json& v, const std::string& what, Variant* out) {
  if (!v.is_string()) throw Error(what + " must be a string");
  if (!ParseVariant(v.get<std::string>(), out))
    throw Error(what + " must be \"paper\", \"streaming\", \"gru\" or \"vae\", not " +
                v.dump(-1, ' ', false, json::error_handler_t::replace));
}

void Read(const json& v, const std::string& what, int* out) {
  if (!v.is_number_integer()) throw Error(what + " must be an integer");
  // Read wide and range-checked: get<int>() would wrap 2^32 + 3 to 3.
  const bool fits =
      v.is_number_unsigned()
          ? v.get<std::uint64_t>() <= static_cast<std::uint64_t>(kMaxMagnitude)
          : v.get<std::int64_t>() >= -kMaxMagnitude && v.get<std::int64_t>() <= kMaxMagnitude;
  if (!fits) throw Error(what + " = " + v.dump() + " is out of range");
  *out = static_cast<int>(v.get<std::int64_t>());
}

void Read(const json& v, const std::string& what, bool* out) {
  if (!v.is_boolean()) throw Error(what + " must be a boolean");
  *out = v.get<bool>();
}

}  // namespace

const char* VariantName(Variant v) {
  for (const VariantNameEntry& e : kVariantNames)
    if (e.variant == v) return e.name;
  throw Error("VariantName: not a Variant");
}

bool ParseVariant(const std::string& name, Variant* out) {
  for (const VariantNameEntry& e : kVariantNames)
    if (name == e.name) {
      *out = e.variant;
      return true;
    }
  return false;
}

json ModelArchToJson(const ModelArch& arch) {
  json j = json::object();
  for (const Field& f : kFields)
    std::visit(
        [&](auto member) {
          if constexpr (std::is_same_v<decltype(member), Variant ModelArch::*>)
            j[f.key] = VariantName(arch.*member);
          else
            j[f.key] = arch.*member;
        },
        f.member);
  return j;
}

ModelArch ModelArchFromJson(const json& model, const std::string& where) {
  ModelArch arch;
  for (const Field& f : kFields) {
    const auto v = model.find(f.key);
    if (v == model.end()) {
      if (f.in_every_file) throw Error(where + f.key + " is missing");
      continue;
    }
    std::visit([&](auto member) { Read(*v, where + f.key, &(arch.*member)); }, f.member);
  }
  return arch;
}

}  // namespace ap
