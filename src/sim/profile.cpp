#include "tandem/sim/profile.hpp"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include <nlohmann/json.hpp>
#include <sstream>

#include "tandem/core/error.hpp"
#include "tandem/core/random.hpp"

namespace tandem::sim {

double draw_uniform(const Range& range, Rng& rng) {
  return range.low + (range.high - range.low) * rng.uniform();
}

namespace {
CollaboratorProfile make(std::string name, double height, double reach, double speed, Range work,
                         Range pause) {
  CollaboratorProfile p;
  p.name = std::move(name);
  p.hand_height = height;
  p.reach = reach;
  p.speed = speed;
  p.work = work;
  p.pause = pause;
  return p;
}
}  // namespace

std::string profile_json(const CollaboratorProfile& p) {
  const auto range = [](const Range& r) { return nlohmann::json::array({r.low, r.high}); };
  return nlohmann::json{{"name", p.name},
                        {"hand_height", p.hand_height},
                        {"reach", p.reach},
                        {"speed", p.speed},
                        {"work", range(p.work)},
                        {"pause", range(p.pause)},
                        {"reaction", range(p.reaction)},
                        {"sway", p.sway},
                        {"left_handed", p.left_handed},
                        {"handover_offset", p.handover_offset}}
      .dump();
}

CollaboratorProfile recorded_profile(const std::string& name, const std::string& collaborator_json,
                                     const std::string& where) {
  try {
    const nlohmann::json j = nlohmann::json::parse(collaborator_json);
    if (!j.contains("hand_height")) return profile_by_name(name);  // recorded before populations
    const auto range = [&j](const char* key) {
      return Range{j.at(key).at(0).get<double>(), j.at(key).at(1).get<double>()};
    };
    CollaboratorProfile p;
    p.name = j.at("name").get<std::string>();
    p.hand_height = j.at("hand_height").get<double>();
    p.reach = j.at("reach").get<double>();
    p.speed = j.at("speed").get<double>();
    p.work = range("work");
    p.pause = range("pause");
    p.reaction = range("reaction");
    p.sway = j.at("sway").get<double>();
    p.left_handed = j.at("left_handed").get<bool>();
    p.handover_offset = j.at("handover_offset").get<double>();
    return p;
  } catch (const nlohmann::json::exception& e) {
    throw DataError(fmt::format("{}: attribute 'collaborator' is not a profile's parameters: {}",
                                where, e.what()));
  }
}

const std::vector<CollaboratorProfile>& training_profiles() {
  static const std::vector<CollaboratorProfile> profiles = {
      make("train-1", 0.14, 0.10, 0.35, {3.0, 6.0}, {0.5, 3.0}),
      make("train-2", 0.17, 0.12, 0.30, {4.0, 7.0}, {0.5, 3.5}),
      make("train-3", 0.12, 0.08, 0.45, {2.5, 5.0}, {0.3, 2.5}),
  };
  return profiles;
}

const std::vector<CollaboratorProfile>& held_out_profiles() {
  static const std::vector<CollaboratorProfile> profiles = {
      make("held-out-1", 0.20, 0.13, 0.25, {3.5, 6.5}, {0.5, 3.0}),  // high hand, slow
      make("held-out-2", 0.10, 0.07, 0.55, {2.0, 4.5}, {0.3, 2.0}),  // low hand, fast
  };
  return profiles;
}

CollaboratorProfile draw_participant(int index, std::uint64_t seed) {
  const CollaboratorProfile& a = held_out_profiles()[0];
  const CollaboratorProfile& b = held_out_profiles()[1];
  Rng rng(seed ^ (0xA24BAED4963EE407ULL * static_cast<std::uint64_t>(index + 1)));
  const auto between = [&rng](double x, double y) { return x + (y - x) * rng.uniform(); };
  CollaboratorProfile p =
      make(fmt::format("participant-{}", index), between(a.hand_height, b.hand_height),
           between(a.reach, b.reach), between(a.speed, b.speed), {}, {});
  p.work = {between(a.work.low, b.work.low), between(a.work.high, b.work.high)};
  p.pause = {between(a.pause.low, b.pause.low), between(a.pause.high, b.pause.high)};
  return p;
}

const CollaboratorProfile& profile_by_name(const std::string& name) {
  std::vector<std::string> known;
  for (const auto* group : {&training_profiles(), &held_out_profiles()}) {
    for (const CollaboratorProfile& p : *group) {
      if (p.name == name) return p;
      known.push_back(p.name);
    }
  }
  throw ConfigError(
      fmt::format("unknown collaborator profile '{}'; known: {} (or the groups "
                  "'train' and 'held-out')",
                  name, fmt::join(known, ", ")));
}

std::vector<CollaboratorProfile> resolve_profiles(const std::string& list) {
  std::vector<CollaboratorProfile> out;
  std::stringstream stream(list);
  std::string item;
  while (std::getline(stream, item, ',')) {
    if (item == "train") {
      out.insert(out.end(), training_profiles().begin(), training_profiles().end());
    } else if (item == "held-out") {
      out.insert(out.end(), held_out_profiles().begin(), held_out_profiles().end());
    } else if (!item.empty()) {
      out.push_back(profile_by_name(item));
    }
  }
  if (out.empty()) {
    throw ConfigError(
        fmt::format("--profiles '{}' names no profile (use e.g. train, held-out or "
                    "train-1,held-out-2)",
                    list));
  }
  return out;
}

}  // namespace tandem::sim
