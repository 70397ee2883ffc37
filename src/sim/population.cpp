#include "tandem/sim/population.hpp"

#include <fmt/format.h>
#include <fmt/ranges.h>
#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <cmath>

#include "tandem/core/error.hpp"

namespace tandem::sim {

namespace {

Bands band(double low, double high) { return {{{low, high}}}; }
Bands two_bands(Range below, Range above) { return {{below, above}}; }

struct Parameter {
  const char* key;
  const char* unit;
  Bands Population::*field;
};

constexpr Parameter kParameters[] = {
    {"hand_height", "m", &Population::hand_height},
    {"reach", "m", &Population::reach},
    {"speed", "m/s", &Population::speed},
    {"work", "s", &Population::work},
    {"pause", "s", &Population::pause},
    {"handover_offset", "m", &Population::handover_offset},
};

std::string describe(const Bands& b) {
  std::vector<std::string> parts;
  for (const Range& r : b.bands) parts.push_back(fmt::format("[{}, {}]", r.low, r.high));
  return fmt::format("{}", fmt::join(parts, " and "));
}

// FNV-1a: the name decides the population's stream of people, so two populations never share one
std::uint64_t name_stream(const std::string& name) {
  std::uint64_t h = 0xCBF29CE484222325ULL;
  for (const unsigned char c : name) h = (h ^ c) * 0x100000001B3ULL;
  return h;
}

}  // namespace

double Bands::draw(Rng& rng) const {
  double total = 0.0;
  for (const Range& r : bands) total += r.high - r.low;
  if (total <= 0.0) return bands[rng.below(bands.size())].low;
  double u = rng.uniform() * total;
  for (const Range& r : bands) {
    if (u <= r.high - r.low) return r.low + u;
    u -= r.high - r.low;
  }
  return bands.back().high;
}

bool Bands::contains(double value) const {
  return std::any_of(bands.begin(), bands.end(),
                     [value](const Range& r) { return r.low <= value && value <= r.high; });
}

const Population& teleoperator_envelope() {
  static const Population envelope = [] {
    Population p;
    p.name = "teleoperator envelope";
    p.hand_height = band(0.09, 0.21);
    p.reach = band(0.06, 0.14);
    p.speed = band(0.20, 0.60);
    p.work = band(2.0, 7.0);
    p.pause = band(0.5, 3.0);
    p.handover_offset = band(-0.04, 0.04);
    p.left_handed = 1.0;
    return p;
  }();
  return envelope;
}

void Population::validate() const {
  const std::string who = fmt::format("population '{}'", name);
  if (name.empty()) throw ConfigError("a population needs a name");
  if (!(left_handed >= 0.0 && left_handed <= 1.0)) {
    throw ConfigError(
        fmt::format("{}: left_handed must be a fraction in [0, 1], got {}", who, left_handed));
  }
  std::vector<std::string> unserved;
  for (const Parameter& parameter : kParameters) {
    const Bands& b = this->*parameter.field;
    if (b.bands.empty()) {
      throw ConfigError(fmt::format("{}: {} has no band (give [low, high] in {})", who,
                                    parameter.key, parameter.unit));
    }
    std::vector<Range> sorted = b.bands;
    for (const Range& r : sorted) {
      if (!std::isfinite(r.low) || !std::isfinite(r.high)) {
        throw ConfigError(
            fmt::format("{}: {} band [{}, {}] is not finite", who, parameter.key, r.low, r.high));
      }
      if (r.low > r.high) {
        throw ConfigError(fmt::format("{}: {} band [{}, {}] is reversed (low > high)", who,
                                      parameter.key, r.low, r.high));
      }
    }
    std::sort(sorted.begin(), sorted.end(),
              [](const Range& a, const Range& b) { return a.low < b.low; });
    for (std::size_t i = 1; i < sorted.size(); ++i) {
      if (sorted[i].low <= sorted[i - 1].high) {
        throw ConfigError(fmt::format("{}: {} bands {} overlap", who, parameter.key, describe(b)));
      }
    }
    const Range& served = (teleoperator_envelope().*parameter.field).bands.front();
    if (sorted.front().low < served.low || sorted.back().high > served.high) {
      unserved.push_back(fmt::format("{} {} (served: [{}, {}] {})", parameter.key, describe(b),
                                     served.low, served.high, parameter.unit));
    }
  }
  if (!unserved.empty()) {
    throw ConfigError(
        fmt::format("{}: the scripted teleoperator is not known to serve these people: {}", who,
                    fmt::join(unserved, "; ")));
  }
}

CollaboratorProfile Population::person(int index, std::uint64_t seed) const {
  // a generator of its own per person: person i is the same whichever others are drawn
  std::uint64_t state = name_stream(name) ^ (seed * 0x9E3779B97F4A7C15ULL) ^
                        (0xD1B54A32D192ED03ULL * static_cast<std::uint64_t>(index + 1));
  Rng rng(state);
  CollaboratorProfile p;
  p.name = fmt::format("{}-{}-{}", name, seed, index);
  p.hand_height = hand_height.draw(rng);
  p.reach = reach.draw(rng);
  p.speed = speed.draw(rng);
  const double work_mean = work.draw(rng);
  const double pause_mean = pause.draw(rng);
  p.work = {0.7 * work_mean, 1.3 * work_mean};
  p.pause = {0.3 * pause_mean, 1.7 * pause_mean};
  p.handover_offset = handover_offset.draw(rng);
  p.left_handed = rng.uniform() < left_handed;
  return p;
}

bool Population::covers(const CollaboratorProfile& person) const {
  return hand_height.contains(person.hand_height) && reach.contains(person.reach) &&
         speed.contains(person.speed) &&
         work.contains(0.5 * (person.work.low + person.work.high)) &&
         pause.contains(0.5 * (person.pause.low + person.pause.high)) &&
         handover_offset.contains(person.handover_offset);
}

std::string Population::to_yaml() const {
  YAML::Emitter out;
  out << YAML::BeginMap << YAML::Key << "name" << YAML::Value << name;
  for (const Parameter& parameter : kParameters) {
    out << YAML::Key << parameter.key << YAML::Value << YAML::Flow << YAML::BeginSeq;
    for (const Range& r : (this->*parameter.field).bands)
      out << YAML::Flow << YAML::BeginSeq << r.low << r.high << YAML::EndSeq;
    out << YAML::EndSeq;
  }
  out << YAML::Key << "left_handed" << YAML::Value << left_handed << YAML::EndMap;
  return std::string(out.c_str()) + "\n";
}

const std::vector<Population>& builtin_populations() {
  static const std::vector<Population> populations = [] {
    // the span of the demonstration profiles train-1..3 (src/sim/profile.cpp)
    Population demonstrators;
    demonstrators.name = "demonstrators";
    demonstrators.hand_height = band(0.12, 0.17);
    demonstrators.reach = band(0.08, 0.12);
    demonstrators.speed = band(0.30, 0.45);
    demonstrators.work = band(3.75, 5.5);
    demonstrators.pause = band(1.4, 2.0);
    demonstrators.handover_offset = band(-0.02, 0.02);
    demonstrators.left_handed = 0.2;
    Population inside = demonstrators;
    inside.name = "new-inside";
    Population outside;
    outside.name = "new-outside";
    outside.hand_height = two_bands({0.09, 0.11}, {0.18, 0.21});
    outside.reach = two_bands({0.06, 0.07}, {0.13, 0.14});
    outside.speed = two_bands({0.20, 0.27}, {0.50, 0.60});
    outside.work = two_bands({2.0, 3.25}, {6.0, 7.0});
    outside.pause = two_bands({0.5, 1.2}, {2.3, 3.0});
    outside.handover_offset = two_bands({-0.04, -0.03}, {0.03, 0.04});
    outside.left_handed = 0.5;
    std::vector<Population> all{demonstrators, inside, outside};
    for (const Population& p : all) p.validate();  // so population_by_name returns valid ones
    return all;
  }();
  return populations;
}

Population population_by_name(const std::string& name_or_path) {
  const std::filesystem::path path(name_or_path);
  if (path.extension() == ".yaml" || path.extension() == ".yml") return load_population(path);
  std::vector<std::string> known;
  for (const Population& p : builtin_populations()) {
    if (p.name == name_or_path) return p;
    known.push_back(p.name);
  }
  throw ConfigError(
      fmt::format("unknown population '{}'; built in: {} (or a population file, "
                  "NAME.yaml)",
                  name_or_path, fmt::join(known, ", ")));
}

Population load_population(const std::filesystem::path& path) {
  const std::string where = path.string();
  if (!std::filesystem::is_regular_file(path)) {
    throw DataError(fmt::format("{}: no such population file", where));
  }
  YAML::Node root;
  try {
    root = YAML::LoadFile(where);
  } catch (const YAML::Exception& e) {
    throw DataError(fmt::format("{}: not valid YAML: {}", where, e.what()));
  }
  if (!root.IsMap()) throw DataError(fmt::format("{}: expected a map of parameters", where));
  const auto number = [&where](const YAML::Node& node, const std::string& field) {
    try {
      return node.as<double>();
    } catch (const YAML::Exception&) {
      throw DataError(fmt::format("{}: {}: expected a number, got '{}'", where, field,
                                  node.IsScalar() ? node.Scalar() : "a list or map"));
    }
  };
  Population p;
  if (!root["name"] || !root["name"].IsScalar()) {
    throw DataError(fmt::format("{}: name: expected the population's name", where));
  }
  p.name = root["name"].Scalar();
  for (const Parameter& parameter : kParameters) {
    const YAML::Node node = root[parameter.key];
    Bands& bands = p.*parameter.field;
    if (!node) {
      if (std::string(parameter.key) == "handover_offset") {
        bands = band(0.0, 0.0);
        continue;
      }
      throw DataError(
          fmt::format("{}: {}: missing (expected [low, high] in {}, or a list of "
                      "such bands)",
                      where, parameter.key, parameter.unit));
    }
    const auto pair = [&](const YAML::Node& b) {
      if (!b.IsSequence() || b.size() != 2 || !b[0].IsScalar()) {
        throw DataError(fmt::format("{}: {}: expected [low, high] or a list of [low, high]", where,
                                    parameter.key));
      }
      return Range{number(b[0], parameter.key), number(b[1], parameter.key)};
    };
    if (!node.IsSequence()) {
      throw DataError(fmt::format("{}: {}: expected [low, high] or a list of [low, high]", where,
                                  parameter.key));
    }
    if (node.size() > 0 && node[0].IsScalar()) {
      bands.bands.push_back(pair(node));
    } else {
      for (const YAML::Node& b : node) bands.bands.push_back(pair(b));
    }
  }
  if (root["left_handed"]) p.left_handed = number(root["left_handed"], "left_handed");
  for (const auto& entry : root) {
    const std::string key = entry.first.as<std::string>();
    const bool known = key == "name" || key == "left_handed" ||
                       std::any_of(std::begin(kParameters), std::end(kParameters),
                                   [&key](const Parameter& q) { return key == q.key; });
    if (!known) throw DataError(fmt::format("{}: unknown field '{}'", where, key));
  }
  try {
    p.validate();
  } catch (const ConfigError& e) {
    throw ConfigError(fmt::format("{}: {}", where, e.what()));
  }
  return p;
}

}  // namespace tandem::sim
