// The msgpack-numpy codec against what openpi's packer writes and reads (python3-msgpack).

#include "tandem/wire/msgpack_numpy.hpp"

#include <fmt/format.h>
#include <gtest/gtest.h>
#include <sys/resource.h>

#include "serve/client_runner.hpp"
#include "tandem/core/error.hpp"
#include "tandem/core/random.hpp"
#include "tandem/wire/observation_schema.hpp"

namespace tandem::wire {
namespace {

std::vector<std::uint8_t> from_hex(const std::string& hex) {
  std::vector<std::uint8_t> bytes;
  for (std::size_t i = 0; i + 1 < hex.size(); i += 2)
    bytes.push_back(static_cast<std::uint8_t>(std::stoi(hex.substr(i, 2), nullptr, 16)));
  return bytes;
}

std::string to_hex(const std::string& bytes) {
  std::string hex;
  for (unsigned char c : bytes) hex += fmt::format("{:02x}", c);
  return hex;
}

std::string error_of(const std::vector<std::uint8_t>& frame) {
  try {
    (void)decode_message(frame);
  } catch (const ProtocolError& e) {
    return e.what();
  }
  return "";
}

TEST(MsgpackNumpy, DecodesWhatOpenpiClientsPack) {
  const auto frame = from_hex(test::run_client("pack", {})["hex"].get<std::string>());
  const Message m = decode_message(frame);
  const auto& state = std::get<NdArray>(m.at("observation/state"));
  EXPECT_EQ(state.dtype, "<f4");
  EXPECT_EQ(state.shape, (std::vector<std::int64_t>{2, 3}));
  const std::vector<double> v = state.to_doubles("observation/state");
  for (int i = 0; i < 6; ++i) EXPECT_DOUBLE_EQ(v[i], i / 4.0);
  const auto& image = std::get<NdArray>(m.at("observation/image"));
  EXPECT_EQ(image.dtype, "|u1");
  EXPECT_EQ(image.shape, (std::vector<std::int64_t>{2, 3, 4, 3}));
  ASSERT_EQ(image.data.size(), 72U);
  EXPECT_EQ(image.data[71], 71);
  EXPECT_EQ(std::get<std::string>(m.at("prompt")), "pick up the leg");
  // nested maps flatten with "/"; numpy scalars arrive as plain numbers
  EXPECT_DOUBLE_EQ(std::get<double>(m.at("nested/gain")), 0.5);
  EXPECT_EQ(std::get<std::int64_t>(m.at("nested/count")), 7);
  EXPECT_TRUE(std::get<bool>(m.at("nested/flag")));
  const auto& f64 = std::get<NdArray>(m.at("nested/f64"));
  EXPECT_EQ(f64.to_doubles("f64"), (std::vector<double>{1.5, -2.25}));
  const auto& empty = std::get<NdArray>(m.at("empty"));
  EXPECT_EQ(empty.shape, (std::vector<std::int64_t>{0, 8}));
  EXPECT_EQ(empty.elements(), 0);
  EXPECT_THROW((void)image.to_doubles("observation/image"), ProtocolError);
}

TEST(MsgpackNumpy, WritesWhatOpenpiClientsUnpack) {
  const std::vector<double> values{0.1, -0.2, 0.3, 0, 0, 0, 1, 0.5, 1e-9, 2, 3, 4, 5, 6, 7, 8};
  MessageWriter w;
  w.map(3);
  w.key("actions");
  w.array(NdArray::from_doubles(values, {2, 8}));
  w.key("server_timing");
  w.json({{"infer_ms", 1.25}, {"ok", true}});
  w.key("note");
  w.string("two rows");
  const nlohmann::json r = test::run_client("unpack", {{"hex", to_hex(w.bytes())}});
  EXPECT_EQ(r["actions"]["dtype"], "<f8");
  EXPECT_EQ(r["actions"]["shape"], nlohmann::json::array({2, 8}));
  EXPECT_EQ(r["actions"]["values"].get<std::vector<double>>(), values);
  EXPECT_DOUBLE_EQ(r["server_timing"]["infer_ms"].get<double>(), 1.25);
  EXPECT_EQ(r["server_timing"]["ok"], true);
  EXPECT_EQ(r["note"], "two rows");
}

TEST(MsgpackNumpy, RejectsMalformedFramesWithAClearMessage) {
  const auto good = from_hex(test::run_client("pack", {})["hex"].get<std::string>());
  auto truncated = good;
  truncated.pop_back();
  EXPECT_NE(error_of(truncated).find("truncated"), std::string::npos) << error_of(truncated);
  auto extra = good;
  extra.push_back(0xc0);
  EXPECT_NE(error_of(extra).find("1 bytes after the end"), std::string::npos) << error_of(extra);
  EXPECT_NE(error_of({0x93, 1, 2, 3}).find("must be a msgpack map"), std::string::npos);
  // a map whose list claims 2^32 - 1 items in a 7-byte frame: refused, nothing allocated
  EXPECT_NE(error_of({0x81, 0xa1, 'a', 0xdd, 0xff, 0xff, 0xff, 0xff}).find("a list of 4294967295"),
            std::string::npos);
  std::vector<std::uint8_t> deep(200, 0x91);  // 200 nested one-element arrays
  deep.insert(deep.begin(), {0x81, 0xa1, 'a'});
  deep.push_back(0x01);
  EXPECT_NE(error_of(deep).find("nested deeper than 16"), std::string::npos) << error_of(deep);
  // {P: {c0: nil, c1: nil, ...}} with a 600-byte P and 600-byte children: each key alone is
  // short, but decoding would store P/c for every child (1201 bytes each, at most 1024)
  const auto str16 = [](std::vector<std::uint8_t>& out, std::size_t n, std::uint8_t fill) {
    out.insert(out.end(), {0xda, static_cast<std::uint8_t>(n >> 8), static_cast<std::uint8_t>(n)});
    out.insert(out.end(), n, fill);
  };
  std::vector<std::uint8_t> long_keys{0x81};
  str16(long_keys, 600, 'p');
  long_keys.insert(long_keys.end(), {0xde, 0x00, 0x02});
  for (std::uint8_t child : {'a', 'b'}) {
    str16(long_keys, 600, child);
    long_keys.push_back(0xc0);
  }
  EXPECT_NE(error_of(long_keys).find("frame refused before decoding: a key of 1201 bytes"),
            std::string::npos)
      << error_of(long_keys);
  long_keys = {0x81};  // the same 600-byte keys one level apart are fine
  str16(long_keys, 600, 'p');
  long_keys.push_back(0xc0);
  EXPECT_EQ(decode_message(long_keys).size(), 1U);

  // an array whose bytes do not match its dtype and shape names the key and both sizes
  const auto array_frame = [](const NdArray& a) {
    MessageWriter w;
    w.map(1);
    w.key("observation/state");
    w.array(a);
    const std::string b = w.bytes();
    return std::vector<std::uint8_t>(b.begin(), b.end());
  };
  NdArray a{"<f4", {2, 13}, std::vector<std::uint8_t>(24)};
  EXPECT_NE(error_of(array_frame(a))
                .find("\"observation/state\": 24 bytes of data for shape [2, 13] and dtype <f4 "
                      "(104 bytes expected)"),
            std::string::npos)
      << error_of(array_frame(a));
  a = {"<c16", {1}, std::vector<std::uint8_t>(16)};
  EXPECT_NE(error_of(array_frame(a)).find("complex"), std::string::npos);
  a = {"float32", {1}, std::vector<std::uint8_t>(4)};
  EXPECT_NE(error_of(array_frame(a)).find("not a numpy dtype string"), std::string::npos);
  a = {"<f4", {1 << 30, 1 << 30, 1 << 30}, std::vector<std::uint8_t>(4)};
  EXPECT_NE(error_of(array_frame(a)).find("too large"), std::string::npos)
      << error_of(array_frame(a));
}

// 100k seeded random mutations of a real frame: every outcome is a message or a ProtocolError
TEST(MsgpackNumpy, SurvivesAHundredThousandRandomMutations) {
  const auto good = from_hex(test::run_client("pack", {})["hex"].get<std::string>());
  Rng rng(2026);
  int accepted = 0, rejected = 0;
  for (int trial = 0; trial < 100000; ++trial) {
    std::vector<std::uint8_t> f = good;
    const int edits = 1 + static_cast<int>(rng.below(4));
    for (int e = 0; e < edits && !f.empty(); ++e) {
      const std::size_t at = rng.below(f.size());
      switch (rng.below(5)) {
        case 0:
          f[at] = static_cast<std::uint8_t>(rng.below(256));
          break;
        case 1:
          f[at] ^= static_cast<std::uint8_t>(1u << rng.below(8));
          break;
        case 2:
          f.insert(f.begin() + static_cast<std::ptrdiff_t>(at),
                   static_cast<std::uint8_t>(rng.below(256)));
          break;
        case 3:
          f.erase(f.begin() + static_cast<std::ptrdiff_t>(at));
          break;
        default:
          f.resize(at);
      }
    }
    try {
      const Message m = decode_message(f);
      for (const auto& [key, value] : m) {
        if (const auto* a = std::get_if<NdArray>(&value)) {
          ASSERT_EQ(a->data.size(),
                    static_cast<std::size_t>(a->elements()) * dtype_size(a->dtype, key));
        }
      }
      ++accepted;
    } catch (const ProtocolError&) {
      ++rejected;
    }
  }
  EXPECT_GT(accepted, 1000);
  EXPECT_GT(rejected, 1000);
}

// --- hostile frames: refused before anything the size of the frame is built -------------------

// peak resident memory of this process so far, in bytes (each test runs in its own process under
// ctest, so the peak before a call is what the test itself has built)
std::size_t peak_rss_bytes() {
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  return static_cast<std::size_t>(usage.ru_maxrss) * 1024;
}

// a map {key: value} where `value` is already msgpack-encoded
std::vector<std::uint8_t> one_entry(const std::string& key, std::vector<std::uint8_t> value) {
  std::vector<std::uint8_t> f{0x81, static_cast<std::uint8_t>(0xa0 | key.size())};
  f.reserve(2 + key.size() + value.size());
  for (const char c : key) f.push_back(static_cast<std::uint8_t>(c));
  f.insert(f.end(), value.begin(), value.end());
  return f;
}

void put_u32(std::vector<std::uint8_t>& f, std::uint32_t n) {
  for (int shift = 24; shift >= 0; shift -= 8) f.push_back(static_cast<std::uint8_t>(n >> shift));
}

// a policy reading [2, 7] float states and one 96 x 96 camera, as a tandem server announces it
ObservationSchema camera_policy_schema() {
  return ObservationSchema::from_metadata(
      {{"obs_horizon", 2},
       {"state_keys", {"eef_pos", "eef_quat"}},
       {"state_widths", {{"eef_pos", 3}, {"eef_quat", 4}}},
       {"image_keys", {"scene_image"}},
       {"observation_fields",
        {{{"key", "observation/state"}, {"input", "state"}, {"shape", {2, 7}}, {"dtype", "<f4"}},
         {{"key", "observation/image"},
          {"input", "scene_image"},
          {"shape", {2, 96, 96, 3}},
          {"dtype", "|u1"}}}}});
}

TEST(ObservationSchema, MetadataWithoutOneWellShapedFieldPerCameraIsRefused) {
  const ObservationSchema good = camera_policy_schema();
  EXPECT_EQ(good.image_keys(), std::vector<std::string>{"scene_image"});
  const nlohmann::json state = {
      {"key", "observation/state"}, {"input", "state"}, {"shape", {2, 7}}, {"dtype", "<f4"}};
  const auto metadata = [&](const nlohmann::json& image_keys, const nlohmann::json& fields) {
    return nlohmann::json{{"obs_horizon", 2},
                          {"state_keys", {"eef_pos", "eef_quat"}},
                          {"state_widths", {{"eef_pos", 3}, {"eef_quat", 4}}},
                          {"image_keys", image_keys},
                          {"observation_fields", fields}};
  };
  const auto refused = [](const nlohmann::json& m) {
    try {
      (void)ObservationSchema::from_metadata(m);
    } catch (const ProtocolError& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  const nlohmann::json image = {
      {"key", "observation/image"}, {"input", "scene_image"}, {"dtype", "|u1"}};
  nlohmann::json flat = image;
  flat["shape"] = {2, 96};
  nlohmann::json stranger = image;
  stranger["input"] = "x";
  stranger["shape"] = nlohmann::json::array();
  EXPECT_NE(refused(metadata({"scene_image"}, {state, flat}))
                .find("has shape [2, 96], expected [2, height"),
            std::string::npos);
  EXPECT_NE(refused(metadata({"scene_image"}, nlohmann::json::array({state})))
                .find("\"scene_image\" has 0 observation fields"),
            std::string::npos);
  EXPECT_NE(refused(metadata(nlohmann::json::array(), {state, stranger}))
                .find("reads \"x\", which is neither state"),
            std::string::npos);
}

std::string refusal(const std::vector<std::uint8_t>& frame, const DecodeLimits& limits) {
  try {
    (void)decode_message(frame, limits);
  } catch (const ProtocolError& e) {
    return e.what();
  }
  return "";
}

TEST(MsgpackNumpy, AFiftyMegabyteListIsRefusedBeforeAnyValueIsBuilt) {
  // 50 million small integers under observation/state: msgpack's unpacker alone would build
  // 50 M objects of 16 bytes (0.8 GB) before any shape check
  std::vector<std::uint8_t> list{0xdd};
  put_u32(list, 50'000'000);
  list.resize(list.size() + 50'000'000, 0x01);
  const auto frame = one_entry("observation/state", std::move(list));
  const std::size_t before = peak_rss_bytes();
  for (const DecodeLimits& limits : {DecodeLimits{}, camera_policy_schema().decode_limits()}) {
    const std::string e = refusal(frame, limits);
    EXPECT_NE(e.find("a list of 50000000 items"), std::string::npos) << e;
  }
  EXPECT_LT(peak_rss_bytes() - before, 8u << 20);
}

TEST(MsgpackNumpy, ASixtyFourMebibyteArrayOfTheWrongShapeIsRefusedBeforeItsDataIsCopied) {
  // a well-formed numpy array whose header does not fit the policy's image field
  MessageWriter w;
  w.map(1);
  w.key("observation/image");
  w.array(NdArray{"|u1", {64 << 20}, std::vector<std::uint8_t>(64u << 20, 7)});
  const std::string bytes = w.bytes();
  const std::vector<std::uint8_t> frame(bytes.begin(), bytes.end());
  const std::size_t before = peak_rss_bytes();
  const std::string e = refusal(frame, camera_policy_schema().decode_limits());
  EXPECT_NE(e.find("\"observation/image\" has shape [67108864], expected [2, 96, 96, 3]"),
            std::string::npos)
      << e;
  EXPECT_LT(peak_rss_bytes() - before, 8u << 20);
}

TEST(MsgpackNumpy, KeysTheSchemaDoesNotReadAreCheckedButNotCopied) {
  MessageWriter w;
  w.map(3);
  w.key("observation/state");
  w.array(NdArray::from_floats(std::vector<float>(14, 0.5f), {2, 7}));
  w.key("observation/joints");  // an extra key a client sends along
  w.array(NdArray{"|u1", {16 << 20}, std::vector<std::uint8_t>(16u << 20, 1)});
  w.key("prompt");
  w.string("hand over the leg");
  const std::string bytes = w.bytes();
  const std::vector<std::uint8_t> frame(bytes.begin(), bytes.end());
  const std::size_t before = peak_rss_bytes();
  const Message m = decode_message(frame, camera_policy_schema().decode_limits());
  EXPECT_LT(peak_rss_bytes() - before, 4u << 20);
  ASSERT_TRUE(std::holds_alternative<NdArray>(m.at("observation/state")));
  EXPECT_EQ(std::get<NdArray>(m.at("observation/state")).to_doubles("state")[13], 0.5);
  EXPECT_TRUE(std::holds_alternative<std::monostate>(m.at("observation/joints")));
  EXPECT_TRUE(std::holds_alternative<std::monostate>(m.at("prompt")));  // not in this schema
  // a float64 state is accepted, a float16 one is refused by its header
  MessageWriter h;
  h.map(1);
  h.key("observation/state");
  h.array(NdArray{"<f2", {2, 7}, std::vector<std::uint8_t>(28)});
  const std::string half = h.bytes();
  EXPECT_NE(refusal({half.begin(), half.end()}, camera_policy_schema().decode_limits())
                .find("\"observation/state\" has dtype <f2, expected <f4 or <f8"),
            std::string::npos);
}

TEST(MsgpackNumpy, TheValueCountIsBoundedAcrossManySmallLists) {
  // 5000 lists of 10 items: each list is short, together they pass the frame's value limit
  std::vector<std::uint8_t> outer{0xdd};
  put_u32(outer, 5000);
  for (int i = 0; i < 5000; ++i) {
    outer.push_back(0x9a);  // a fixarray of 10
    outer.insert(outer.end(), 10, 0x01);
  }
  const auto frame = one_entry("x", std::move(outer));
  DecodeLimits limits;
  limits.max_values = 4096;
  EXPECT_NE(refusal(frame, limits).find("more than 4096 values"), std::string::npos)
      << refusal(frame, limits);
  limits.max_values = 1u << 20;
  limits.max_list_items = 100;
  EXPECT_NE(refusal(frame, limits).find("a list of 5000 items"), std::string::npos);
}

}  // namespace
}  // namespace tandem::wire
