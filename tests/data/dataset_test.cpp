#include "tandem/data/dataset.hpp"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <string>
#include <thread>
#include <vector>

#include "oracle.hpp"
#include "tandem/core/error.hpp"
#include "tandem/data/leakage.hpp"
#include "tandem/data/windows.hpp"

namespace tandem {
namespace {

EpisodeRecord episode(int frames, float offset) {
  EpisodeRecord e;
  for (int i = 0; i < frames; ++i) e.timestamps.push_back(0.05 * i);
  FrameMatrix pos(frames, 3);
  for (int i = 0; i < frames; ++i) pos.row(i) << offset + 0.001f * i, 0.2f, 0.3f;
  e.obs["eef_pos"] = pos;
  e.actions = FrameMatrix::Constant(frames, 8, offset);
  e.phase.assign(static_cast<std::size_t>(frames), 1);
  e.robot_phase.assign(static_cast<std::size_t>(frames), 3);
  ImageSeries images;
  images.height = 4;
  images.width = 5;
  for (int i = 0; i < frames * 4 * 5 * 3; ++i)
    images.pixels.push_back(static_cast<std::uint8_t>(i % 251));
  e.images["scene_image"] = images;
  e.events_json = R"([{"t": 0.1, "kind": "signal"}])";
  e.task = "mini-chair";
  e.profile = "train-1";
  e.seed = 42;
  e.success = true;
  e.progress = 0.5;
  return e;
}

DatasetInfo info() {
  DatasetInfo i;
  i.task = "mini-chair";
  i.phase_codes = {{"work", 1}};
  i.robot_phase_codes = {{"wait", 3}};
  return i;
}

TEST(Dataset, RoundTripsEveryArrayAndAttribute) {
  const std::string path = test::temp_dir() + "/demos.h5";
  DatasetWriter writer(path, info());
  for (int d = 0; d < 12; ++d) writer.append(episode(30 + d, static_cast<float>(d)));
  EXPECT_FALSE(std::filesystem::exists(path));  // only the .partial file until close()
  writer.close();
  EXPECT_TRUE(std::filesystem::exists(path));
  EXPECT_FALSE(std::filesystem::exists(path + ".partial"));

  const Dataset dataset(path);
  EXPECT_EQ(dataset.info().task, "mini-chair");
  EXPECT_EQ(dataset.info().robot_phase_codes.at("wait"), 3);
  ASSERT_EQ(dataset.demos().size(), 12u);
  EXPECT_EQ(dataset.demos()[10], "demo_10");  // numeric, not lexicographic, order
  EXPECT_EQ(dataset.mask("valid"), (std::vector<std::string>{"demo_9"}));
  EXPECT_EQ(dataset.mask("train").size(), 11u);
  const EpisodeRecord original = episode(33, 3.0f);
  const EpisodeRecord back = dataset.read("demo_3", true);
  EXPECT_EQ(back.timestamps, original.timestamps);
  EXPECT_EQ(back.obs.at("eef_pos"), original.obs.at("eef_pos"));
  EXPECT_EQ(back.actions, original.actions);
  EXPECT_EQ(back.phase, original.phase);
  EXPECT_EQ(back.images.at("scene_image").pixels, original.images.at("scene_image").pixels);
  EXPECT_EQ(back.events_json, original.events_json);
  EXPECT_EQ(back.seed, 42u);
  EXPECT_TRUE(back.success);
  EXPECT_EQ(back.progress, 0.5);
  EXPECT_TRUE(dataset.read("demo_3", false).images.empty());
}

TEST(Dataset, H5pyReadsTheDocumentedLayout) {
  const std::string path = test::temp_dir() + "/demos.h5";
  DatasetWriter writer(path, info());
  writer.append(episode(20, 1.0f));
  writer.append(episode(25, 2.0f));
  writer.close(2);
  const nlohmann::json layout = test::run_oracle({{"op", "h5_layout"}, {"path", path}});
  const auto& ds = layout["datasets"];
  EXPECT_EQ(ds["data/demo_0/obs/eef_pos"]["dtype"], "<f4");
  EXPECT_EQ(ds["data/demo_0/obs/eef_pos"]["shape"], nlohmann::json::array({20, 3}));
  EXPECT_EQ(ds["data/demo_1/actions"]["shape"], nlohmann::json::array({25, 8}));
  EXPECT_EQ(ds["data/demo_0/actions"]["dtype"], "<f4");
  EXPECT_EQ(ds["data/demo_0/timestamps"]["dtype"], "<f8");
  EXPECT_EQ(ds["data/demo_0/phase"]["dtype"], "<i4");
  EXPECT_EQ(ds["data/demo_0/obs/scene_image"]["dtype"], "|u1");
  EXPECT_EQ(ds["data/demo_0/obs/scene_image"]["shape"], nlohmann::json::array({20, 4, 5, 3}));
  const auto& demo = layout["attrs"]["data/demo_1"];
  EXPECT_EQ(demo["num_samples"], 25);
  EXPECT_EQ(demo["task"], "mini-chair");
  EXPECT_EQ(demo["profile"], "train-1");
  EXPECT_EQ(demo["seed"], 42);
  EXPECT_EQ(demo["progress"], 0.5);
  EXPECT_EQ(layout["success_type"], "bool_");
  EXPECT_EQ(layout["data_attrs"]["task"], "mini-chair");
  EXPECT_EQ(layout["data_attrs"]["fps"], 20.0);
  EXPECT_EQ(layout["data_attrs"]["total"], 45);
  EXPECT_EQ(layout["train"], nlohmann::json::array({"demo_0"}));
  EXPECT_EQ(layout["valid"], nlohmann::json::array({"demo_1"}));
  EXPECT_EQ(layout["eef_pos_first"][0].get<double>(), 1.0);
  EXPECT_EQ(layout["events"][0]["kind"], "signal");
}

TEST(Dataset, ErrorsNameTheFileAndWhatIsMissing) {
  EXPECT_THROW(Dataset("/nonexistent/x.h5"), DataError);
  const std::string text = test::temp_dir() + "/x.h5";
  std::ofstream(text) << "not hdf5";
  try {
    Dataset d(text);
    FAIL();
  } catch (const DataError& e) {
    EXPECT_EQ(std::string(e.what()), text + ": not an HDF5 file");
  }
  EXPECT_THROW(DatasetWriter("/nonexistent/folder/d.h5", info()), DataError);
  EXPECT_FALSE(std::filesystem::exists("/nonexistent/folder/d.h5.partial"));
  const std::string path = test::temp_dir() + "/d.h5";
  DatasetWriter writer(path, info());
  EpisodeRecord bad = episode(10, 0.0f);
  bad.phase.pop_back();
  try {
    writer.append(bad);
    FAIL();
  } catch (const DataError& e) {
    EXPECT_EQ(std::string(e.what()), "episode: 'phase' has 9 frames, the timestamps 10");
  }
}

// Files from another writer, each broken in one place (tests/oracles/oracle.py h5_damage): a
// DataError naming the file, the dataset and what was expected, never a buffer overrun (the ASan
// preset runs this test too) or an allocation of what the file merely declares.
TEST(Dataset, DamagedFilesGiveErrorsNamingTheFileTheDatasetAndTheShape) {
  const std::string dir = test::temp_dir();
  const std::string good = dir + "/good.h5";
  {
    DatasetWriter writer(good, info());
    writer.append(episode(20, 1.0f));
    writer.append(episode(20, 2.0f));
    writer.close(2);
  }
  struct Case {
    std::string damage;
    std::string message;
  };
  const std::vector<Case> cases = {
      {"success_string", ": /data/demo_0: attribute 'success' must be a bool or an integer"},
      {"success_array", ": /data/demo_0: attribute 'success' must be a single value"},
      {"seed_array", ": /data/demo_0: attribute 'seed' must be a single value"},
      {"fps_string", ": /data: attribute 'fps' must be a number"},
      {"mask_2d", ": /mask: 'train' must be a string or a list of strings, has shape 8 x 2"},
      {"mask_numbers", ": /mask: 'train' must hold strings"},
      {"events_2d",
       ": /data/demo_0: 'events' must be a string or a list of strings, has shape 8 x 2"},
      {"events_empty", ": /data/demo_0: 'events' must be one JSON string, has 0 strings"},
      {"actions_3",
       ": /data/demo_0: 'actions' is 20 x 3, expected N x 8 (x, y, z, qx, qy, qz, qw, gripper)"},
      {"timestamps_huge",
       ": /data/demo_0: 'timestamps' has shape 35184372088832, more than the 16 GiB a dataset may "
       "hold"},
      {"phase_short", ": /data/demo_0: episode: 'phase' has 5 frames, the timestamps 20"},
      {"image_4_channels",
       ": /data/demo_0/obs: image 'scene_image' is 20 x 4 x 5 x 4, expected N x H x W x 3 (RGB)"},
      {"image_float",
       ": /data/demo_0/obs: image 'scene_image' holds 4-byte floats, expected uint8 RGB (0..255)"},
  };
  nlohmann::json damages = nlohmann::json::array({"success_int64"});
  for (const Case& c : cases) damages.push_back(c.damage);
  const nlohmann::json paths =
      test::run_oracle({{"op", "h5_damage"}, {"source", good}, {"dir", dir}, {"damages", damages}});
  // another integer type for the flag is read, not overrun
  EXPECT_TRUE(Dataset(paths["success_int64"].get<std::string>()).read("demo_0").success);
  for (const Case& c : cases) {
    const std::string path = paths[c.damage].get<std::string>();
    try {
      const Dataset dataset(path);
      (void)dataset.mask("train");
      (void)dataset.read("demo_0", true);
      ADD_FAILURE() << c.damage << ": no error";
    } catch (const DataError& e) {
      EXPECT_EQ(std::string(e.what()), path + c.message) << c.damage;
    }
  }
}

// An episode make_windows can cut (robot pose and gripper), its frames distinct per demo.
EpisodeRecord windowed_episode(int frames, int demo) {
  EpisodeRecord e = episode(frames, static_cast<float>(demo));
  e.obs["eef_quat"] = FrameMatrix::Zero(frames, 4);
  e.obs["eef_quat"].col(3).setOnes();
  e.obs["gripper"] = FrameMatrix::Zero(frames, 1);
  for (std::size_t i = 0; i < e.images["scene_image"].pixels.size(); ++i)
    e.images["scene_image"].pixels[i] = static_cast<std::uint8_t>((i * 7 + demo * 13) % 251);
  return e;
}

WindowSpec camera_spec() {
  WindowSpec spec;
  spec.state_keys = {"eef_pos"};
  spec.image_keys = {"scene_image"};
  return spec;
}

TEST(ImageCache, LazyWindowsGiveTheInMemoryFramesAndHoldNoMoreThanTheirBound) {
  const std::string path = test::temp_dir() + "/cameras.h5";
  DatasetWriter writer(path, info());
  for (int d = 0; d < 4; ++d) writer.append(windowed_episode(30 + 3 * d, d));
  writer.close();
  const Dataset dataset(path);
  const WindowSet eager = make_windows(dataset, dataset.demos(), camera_spec(), path);
  const std::size_t frame_bytes = 4 * 5 * 3;
  const WindowSet lazy =
      make_windows(dataset, dataset.demos(), camera_spec(), path, 5 * frame_bytes);
  ASSERT_TRUE(lazy.image_cache);
  EXPECT_FALSE(eager.image_cache);
  EXPECT_TRUE(lazy.images.at("scene_image").pixels.empty());
  EXPECT_EQ(lazy.images.at("scene_image").height, 4);
  EXPECT_EQ(lazy.image_frames, eager.image_frames);
  EXPECT_EQ(lazy.fingerprint, eager.fingerprint);
  std::vector<std::int64_t> order;
  for (int i = lazy.size() - 1; i >= 0; i -= 3) order.push_back(i);
  for (int i = 0; i < lazy.size(); i += 2) order.push_back(i);
  const auto expected = eager.gather_images({"scene_image"}, order);
  const auto got = lazy.gather_images({"scene_image"}, order);
  ASSERT_EQ(got[0].pixels.size(), order.size() * 2 * frame_bytes);
  EXPECT_EQ(got[0].pixels, expected[0].pixels);
  ImageCache::Stats s = lazy.image_cache->stats();
  EXPECT_LE(s.bytes, 5 * frame_bytes);
  EXPECT_EQ(s.capacity, 5 * frame_bytes);
  EXPECT_GT(s.misses, static_cast<std::size_t>(lazy.size()) / 2);
  // a window asked for twice in a row is read from the file once
  (void)lazy.gather_images({"scene_image"}, {7});
  const std::size_t misses = lazy.image_cache->stats().misses;
  (void)lazy.gather_images({"scene_image"}, {7});
  EXPECT_EQ(lazy.image_cache->stats().misses, misses);
  EXPECT_GE(lazy.image_cache->stats().hits, s.hits + 2);

  // read ahead: after the prefetch thread has read them, asking costs no file read
  const WindowSet ahead =
      make_windows(dataset, dataset.demos(), camera_spec(), path, std::size_t{1} << 20);
  const std::vector<std::int64_t> batch{3, 9, 20, 41};
  ahead.prefetch_images(batch);
  for (int wait = 0; wait < 1000 && ahead.image_cache->stats().prefetched < 8; ++wait)
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  EXPECT_EQ(ahead.image_cache->stats().prefetched, 8u);  // 4 windows x 2 frames, all distinct
  EXPECT_EQ(ahead.gather_images({"scene_image"}, batch)[0].pixels,
            eager.gather_images({"scene_image"}, batch)[0].pixels);
  EXPECT_EQ(ahead.image_cache->stats().misses, 0u);
}

TEST(ImageCache, MissingShortOrNonUint8ImagesAreRefusedBeforeTraining) {
  const std::string dir = test::temp_dir();
  const std::string good = dir + "/good.h5";
  {
    DatasetWriter writer(good, info());
    writer.append(windowed_episode(20, 0));
    writer.append(windowed_episode(20, 1));
    writer.close(2);
  }
  const nlohmann::json paths = test::run_oracle({{"op", "h5_damage"},
                                                 {"source", good},
                                                 {"dir", dir},
                                                 {"damages", {"image_short", "image_float"}}});
  const auto refused = [](const std::string& file, WindowSpec spec, const std::string& message) {
    const Dataset dataset(file);
    for (const std::size_t cache : {std::size_t{0}, std::size_t{1} << 20}) {
      try {
        (void)make_windows(dataset, dataset.demos(), spec, file, cache);
        ADD_FAILURE() << file << ": accepted, cache " << cache;
      } catch (const DataError& e) {
        EXPECT_NE(std::string(e.what()).find(message), std::string::npos) << e.what();
      }
    }
  };
  WindowSpec wrist = camera_spec();
  wrist.image_keys = {"wrist_image"};
  refused(good, wrist, "/data/demo_0: missing image key \"wrist_image\" that the config needs");
  refused(paths["image_short"].get<std::string>(), camera_spec(), "/data/demo_0");
  refused(paths["image_short"].get<std::string>(), camera_spec(), "has 19 frames");
  refused(paths["image_float"].get<std::string>(), camera_spec(),
          "/data/demo_0/obs: image 'scene_image' holds 4-byte floats, expected uint8 RGB (0..255)");
}

TEST(DatasetWriter, NeverReplacesARecordingUnlessAskedTo) {
  const std::string dir = test::temp_dir();
  const std::string path = dir + "/d.h5";
  {
    DatasetWriter writer(path, info());
    writer.append(episode(10, 1.0f));
    writer.close();
  }
  try {
    DatasetWriter again(path, info());
    FAIL();
  } catch (const DataError& e) {
    EXPECT_EQ(std::string(e.what()),
              path + ": the file exists; choose another output or pass --overwrite to replace it");
  }
  EXPECT_EQ(Dataset(path).demos().size(), 1u);
  // an interrupted recording (a .partial left by a crash) holds finished episodes too
  std::filesystem::rename(path, path + ".partial");
  EXPECT_THROW(DatasetWriter(path, info()), DataError);
  EXPECT_EQ(Dataset(path + ".partial").demos().size(), 1u);
  {
    DatasetWriter replacing(path, info(), true);
    replacing.append(episode(10, 1.0f));
    replacing.append(episode(10, 2.0f));
    replacing.close();
  }
  EXPECT_EQ(Dataset(path).demos().size(), 2u);
}

TEST(MergeDatasets, JoinsRecordingsInOrderAndEveryDemoKeepsItsMask) {
  const std::string dir = test::temp_dir();
  {
    DatasetWriter a(dir + "/a.h5", info());
    for (int d = 0; d < 3; ++d) a.append(episode(10 + d, static_cast<float>(d)));
    a.close(2);  // a: demo_1 valid
    DatasetWriter b(dir + "/b.h5", info());
    for (int d = 0; d < 4; ++d) b.append(episode(20 + d, 10.0f + static_cast<float>(d)));
    b.close(4);  // b: demo_3 valid
  }
  std::vector<std::pair<int, int>> progress;
  EXPECT_EQ(
      merge_datasets({dir + "/a.h5", dir + "/b.h5"}, dir + "/all.h5",
                     {.on_demo = [&](int done, int total) { progress.emplace_back(done, total); }}),
      7);
  EXPECT_EQ(progress.back(), std::make_pair(7, 7));
  const Dataset all(dir + "/all.h5");
  ASSERT_EQ(all.demos().size(), 7u);
  EXPECT_EQ(all.mask("valid"), (std::vector<std::string>{"demo_1", "demo_6"}));
  EXPECT_EQ(all.mask("train").size(), 5u);
  // b's demo_2 is the merged demo_5, every array and attribute included
  const EpisodeRecord original = episode(22, 12.0f);
  const EpisodeRecord back = all.read("demo_5", true);
  EXPECT_EQ(back.timestamps, original.timestamps);
  EXPECT_EQ(back.actions, original.actions);
  EXPECT_EQ(back.obs.at("eef_pos"), original.obs.at("eef_pos"));
  EXPECT_EQ(back.images.at("scene_image").pixels, original.images.at("scene_image").pixels);
  EXPECT_EQ(back.profile, "train-1");
  EXPECT_EQ(back.seed, 42u);
  // h5py sees one file of 7 demos, images still chunked frame by frame and compressed
  const nlohmann::json layout = test::run_oracle({{"op", "h5_layout"}, {"path", dir + "/all.h5"}});
  EXPECT_EQ(layout["data_attrs"]["total"], 10 + 11 + 12 + 20 + 21 + 22 + 23);
  EXPECT_EQ(layout["datasets"]["data/demo_6/obs/scene_image"]["shape"],
            nlohmann::json::array({23, 4, 5, 3}));
  EXPECT_EQ(layout["datasets"]["data/demo_6/obs/scene_image"]["chunks"],
            nlohmann::json::array({1, 4, 5, 3}));
  EXPECT_EQ(layout["datasets"]["data/demo_6/obs/scene_image"]["compression"], "gzip");
  EXPECT_EQ(layout["valid"], nlohmann::json::array({"demo_1", "demo_6"}));

  // an interrupted recording (no masks) is split by position in the merged file
  {
    DatasetWriter c(dir + "/c.h5", info());
    for (int d = 0; d < 3; ++d) c.append(episode(10, 0.0f));
  }  // never closed: c.h5.partial
  merge_datasets({dir + "/c.h5.partial", dir + "/a.h5"}, dir + "/partial.h5");
  // c's demos by position (demo_9, demo_19, ... would be valid: none here), a's demo_1 -> demo_4
  EXPECT_EQ(Dataset(dir + "/partial.h5").mask("valid"), (std::vector<std::string>{"demo_4"}));
  // merging an interrupted recording into its own name would write over the .partial it reads
  EXPECT_THROW(merge_datasets({dir + "/c.h5.partial"}, dir + "/c.h5", {.overwrite = true}),
               DataError);
  EXPECT_EQ(Dataset(dir + "/c.h5.partial").demos().size(), 3u);
}

TEST(MergeDatasets, SuccessfulOnlyLeavesOutTheEpisodesThatDidNotComplete) {
  const std::string dir = test::temp_dir();
  {
    DatasetWriter a(dir + "/a.h5", info());
    for (int d = 0; d < 4; ++d) {
      EpisodeRecord e = episode(10, static_cast<float>(d));
      e.success = d != 2;
      a.append(e);
    }
    a.close(2);  // demo_1 and demo_3 valid
  }
  int last_done = 0;
  EXPECT_EQ(merge_datasets(
                {dir + "/a.h5"}, dir + "/ok.h5",
                {.successful_only = true, .on_demo = [&](int done, int) { last_done = done; }}),
            3);
  EXPECT_EQ(last_done, 4);  // progress counts every demo read
  const Dataset ok(dir + "/ok.h5");
  ASSERT_EQ(ok.demos().size(), 3u);
  EXPECT_EQ(ok.read("demo_2").actions, episode(10, 3.0f).actions);  // a's demo_3
  EXPECT_EQ(ok.mask("valid"), (std::vector<std::string>{"demo_1", "demo_2"}));
  EXPECT_EQ(merge_datasets({dir + "/a.h5"}, dir + "/all.h5"), 4);
  {
    DatasetWriter none(dir + "/none.h5", info());
    EpisodeRecord unfinished = episode(10, 0.0f);
    unfinished.success = false;
    none.append(unfinished);
    none.close();
  }
  try {
    (void)merge_datasets({dir + "/none.h5"}, dir + "/empty.h5", {.successful_only = true});
    ADD_FAILURE() << "an empty merge was accepted";
  } catch (const DataError& e) {
    EXPECT_EQ(std::string(e.what()), dir +
                                         "/empty.h5: none of the 1 demos completed (idle "
                                         "trials never do); merge without --successful-only");
  }
  EXPECT_FALSE(std::filesystem::exists(dir + "/empty.h5"));
  EXPECT_FALSE(std::filesystem::exists(dir + "/empty.h5.partial"));
}

TEST(MergeDatasets, RefusesRecordingsThatDoNotBelongTogether) {
  const std::string dir = test::temp_dir();
  const auto write = [&](const std::string& name, const DatasetInfo& i, int height) {
    DatasetWriter w(dir + "/" + name, i);
    EpisodeRecord e = episode(10, 0.0f);
    e.images["scene_image"].height = height;
    e.images["scene_image"].width = 20 / height;
    w.append(e);
    w.close();
  };
  write("a.h5", info(), 4);
  DatasetInfo other_rate = info();
  other_rate.fps = 15.0;
  write("rate.h5", other_rate, 4);
  write("size.h5", info(), 2);  // 2 x 10 frames instead of 4 x 5
  const auto message = [&](const std::string& second) {
    try {
      merge_datasets({dir + "/a.h5", dir + "/" + second}, dir + "/out-" + second);
    } catch (const DataError& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  EXPECT_EQ(message("rate.h5"), dir + "/a.h5 and " + dir +
                                    "/rate.h5 cannot be merged: /data attribute 'fps' differs (20 "
                                    "vs 15); merge recordings of one task made with the same "
                                    "settings");
  EXPECT_EQ(message("size.h5"), dir + "/size.h5: /data/demo_0 has scene_image 2 x 10, but " + dir +
                                    "/a.h5: /data/demo_0 has scene_image 4 x 5: a merged dataset "
                                    "needs one set of cameras at one image size");
  EXPECT_FALSE(std::filesystem::exists(dir + "/out-rate.h5"));
  EXPECT_FALSE(std::filesystem::exists(dir + "/out-size.h5"));
  EXPECT_FALSE(std::filesystem::exists(dir + "/out-size.h5.partial"));  // nothing half-merged
  // the output is never one of the inputs, and an existing output is kept
  EXPECT_THROW(merge_datasets({dir + "/a.h5"}, dir + "/a.h5", {.overwrite = true}), DataError);
  EXPECT_THROW(merge_datasets({dir + "/a.h5"}, dir + "/rate.h5"), DataError);
  EXPECT_EQ(Dataset(dir + "/rate.h5").info().fps, 15.0);
  EXPECT_THROW(merge_datasets({}, dir + "/none.h5"), DataError);
}

TEST(Leakage, HandWorkedWindows) {
  // 20 Hz frames: waiting (3) for 10 frames, then moving (4); windows every 2 frames, T_p = 3
  // cover i, i+2, i+4: the windows at 0, 2, 4 stay waiting, those at 6 and 8 reach frame 10+
  std::vector<std::int32_t> phase(10, 3);
  phase.insert(phase.end(), 6, 4);
  const LeakageCount c = action_leakage(phase, {3}, 2, 3);
  EXPECT_EQ(c.waiting_windows, 5);
  EXPECT_EQ(c.leaking_windows, 2);
  EXPECT_DOUBLE_EQ(c.fraction(), 0.4);
  // past the end the last frame repeats: a recording that ends waiting never leaks
  EXPECT_EQ(action_leakage(std::vector<std::int32_t>(7, 3), {3}, 2, 16).leaking_windows, 0);
  EXPECT_THROW((void)action_leakage(phase, {3}, 0, 3), ConfigError);
  // several waiting phases: moving from one to the other is still waiting
  std::vector<std::int32_t> two = {0, 0, 0, 0, 3, 3, 3, 3, 4, 4};
  const LeakageCount both = action_leakage(two, {0, 3}, 2, 2);
  EXPECT_EQ(both.waiting_windows, 4);  // frames 0, 2, 4, 6
  EXPECT_EQ(both.leaking_windows, 1);  // only the window at 6 reaches frame 8
}

TEST(Leakage, SplitByTheTransitionThatEndsEachWaitingStretch) {
  // home (0) x4 -> fetch (5) x2 -> wait (3) x4 -> hand-over (4) x2 -> wait x3 to the end;
  // windows every 2 frames with T_p = 2 cover i and i + 2
  const std::vector<std::int32_t> phase = {0, 0, 0, 0, 5, 5, 3, 3, 3, 3, 4, 4, 3, 3, 3};
  const auto by = action_leakage_by_transition(phase, {0, 3}, 2, 2);
  ASSERT_EQ(by.size(), 3U);
  const LeakageCount home = by.at({0, 5});  // windows at 0 (stays) and 2 (reaches frame 4)
  EXPECT_EQ(home.waiting_windows, 2);
  EXPECT_EQ(home.leaking_windows, 1);
  const LeakageCount wait = by.at({3, 4});  // windows at 6 (stays) and 8 (reaches frame 10)
  EXPECT_EQ(wait.waiting_windows, 2);
  EXPECT_EQ(wait.leaking_windows, 1);
  const LeakageCount end = by.at({3, kEpisodeEnd});  // windows at 12 and 14: never leak
  EXPECT_EQ(end.waiting_windows, 2);
  EXPECT_EQ(end.leaking_windows, 0);
  // the totals are action_leakage's
  const LeakageCount total = action_leakage(phase, {0, 3}, 2, 2);
  EXPECT_EQ(total.waiting_windows, 6);
  EXPECT_EQ(total.leaking_windows, 2);
}

}  // namespace
}  // namespace tandem
