#include "tandem/data/dataset.hpp"

#include <fmt/format.h>
#include <fmt/ranges.h>
#include <hdf5.h>

#include <algorithm>
#include <array>
#include <cstdio>
#include <memory>
#include <nlohmann/json.hpp>

#include "tandem/core/action.hpp"
#include "tandem/core/atomic_file.hpp"
#include "tandem/core/error.hpp"

namespace tandem {

namespace {

// closes an HDF5 handle when it goes out of scope
class Handle {
 public:
  Handle(hid_t id, herr_t (*close)(hid_t)) : id_(id), close_(close) {}
  ~Handle() {
    if (id_ >= 0) close_(id_);
  }
  Handle(Handle&& other) noexcept : id_(other.id_), close_(other.close_) { other.id_ = -1; }
  Handle(const Handle&) = delete;
  Handle& operator=(const Handle&) = delete;
  Handle& operator=(Handle&&) = delete;
  operator hid_t() const { return id_; }  // NOLINT: a handle is used where the id is
  [[nodiscard]] bool valid() const { return id_ >= 0; }

 private:
  hid_t id_;
  herr_t (*close_)(hid_t);
};

void quiet() { H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr); }

hid_t string_type() {
  const hid_t t = H5Tcopy(H5T_C_S1);
  H5Tset_size(t, H5T_VARIABLE);
  H5Tset_cset(t, H5T_CSET_UTF8);
  return t;
}

void check(herr_t status, const std::string& what) {
  if (status < 0) throw DataError("HDF5: " + what + " failed");
}

Handle group(hid_t parent, const std::string& name) {
  Handle g(H5Gcreate2(parent, name.c_str(), H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT), H5Gclose);
  if (!g.valid()) throw DataError("HDF5: creating group " + name + " failed");
  return g;
}

void attr_string(hid_t loc, const char* name, const std::string& value) {
  Handle type(string_type(), H5Tclose);
  Handle space(H5Screate(H5S_SCALAR), H5Sclose);
  Handle a(H5Acreate2(loc, name, type, space, H5P_DEFAULT, H5P_DEFAULT), H5Aclose);
  const char* data = value.c_str();
  check(H5Awrite(a, type, &data), std::string("writing attribute ") + name);
}

template <typename T>
void attr_number(hid_t loc, const char* name, hid_t file_type, hid_t memory_type, T value) {
  Handle space(H5Screate(H5S_SCALAR), H5Sclose);
  Handle a(H5Acreate2(loc, name, file_type, space, H5P_DEFAULT, H5P_DEFAULT), H5Aclose);
  check(H5Awrite(a, memory_type, &value), std::string("writing attribute ") + name);
}

// h5py reads an int8 enum {FALSE, TRUE} as numpy.bool_
void attr_bool(hid_t loc, const char* name, bool value) {
  Handle type(H5Tenum_create(H5T_NATIVE_INT8), H5Tclose);
  std::int8_t f = 0;
  std::int8_t t = 1;
  H5Tenum_insert(type, "FALSE", &f);
  H5Tenum_insert(type, "TRUE", &t);
  const std::int8_t v = value ? 1 : 0;
  Handle space(H5Screate(H5S_SCALAR), H5Sclose);
  Handle a(H5Acreate2(loc, name, type, space, H5P_DEFAULT, H5P_DEFAULT), H5Aclose);
  check(H5Awrite(a, type, &v), std::string("writing attribute ") + name);
}

void dataset(hid_t loc, const std::string& name, hid_t file_type, hid_t memory_type,
             const std::vector<hsize_t>& dims, const void* data, bool compress = false) {
  Handle space(H5Screate_simple(static_cast<int>(dims.size()), dims.data(), nullptr), H5Sclose);
  Handle properties(H5Pcreate(H5P_DATASET_CREATE), H5Pclose);
  if (compress && dims[0] > 0) {
    std::vector<hsize_t> chunk = dims;
    chunk[0] = 1;
    H5Pset_chunk(properties, static_cast<int>(chunk.size()), chunk.data());
    H5Pset_deflate(properties, 4);
  }
  Handle d(H5Dcreate2(loc, name.c_str(), file_type, space, H5P_DEFAULT, properties, H5P_DEFAULT),
           H5Dclose);
  if (!d.valid()) throw DataError("HDF5: creating dataset " + name + " failed");
  if (dims[0] > 0)
    check(H5Dwrite(d, memory_type, H5S_ALL, H5S_ALL, H5P_DEFAULT, data), "writing " + name);
}

void strings(hid_t loc, const std::string& name, const std::vector<std::string>& values) {
  Handle type(string_type(), H5Tclose);
  std::vector<const char*> pointers;
  for (const std::string& v : values) pointers.push_back(v.c_str());
  dataset(loc, name, type, type, {values.size()}, pointers.data());
}

void scalar_string(hid_t loc, const std::string& name, const std::string& value) {
  Handle type(string_type(), H5Tclose);
  Handle space(H5Screate(H5S_SCALAR), H5Sclose);
  Handle d(H5Dcreate2(loc, name.c_str(), type, space, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT),
           H5Dclose);
  const char* data = value.c_str();
  check(H5Dwrite(d, type, H5S_ALL, H5S_ALL, H5P_DEFAULT, &data), "writing " + name);
}

nlohmann::json codes_json(const std::map<std::string, int>& codes) {
  nlohmann::json j = nlohmann::json::object();
  for (const auto& [name, code] : codes) j[name] = code;
  return j;
}

// --- reading

std::vector<hsize_t> dims_of(hid_t d) {
  Handle space(H5Dget_space(d), H5Sclose);
  const int rank = H5Sget_simple_extent_ndims(space);
  std::vector<hsize_t> dims(static_cast<std::size_t>(std::max(rank, 0)));
  if (rank > 0) H5Sget_simple_extent_dims(space, dims.data(), nullptr);
  return dims;
}

// "4-byte floats", "2-byte unsigned integers", ...: an HDF5 element type as a reader would say it.
std::string type_text(hid_t type) {
  const std::size_t size = H5Tget_size(type);
  switch (H5Tget_class(type)) {
    case H5T_FLOAT:
      return fmt::format("{}-byte floats", size);
    case H5T_INTEGER:
      return fmt::format("{}-byte {} integers", size,
                         H5Tget_sign(type) == H5T_SGN_NONE ? "unsigned" : "signed");
    case H5T_STRING:
      return "strings";
    default:
      return "a non-numeric type";
  }
}

std::string shape_text(const std::vector<hsize_t>& dims) {
  return dims.empty() ? "scalar" : fmt::format("{}", fmt::join(dims, " x "));
}

// The number of elements of a dataset of shape `dims`, refused above a bound no recording reaches
// (a file can declare a shape far larger than its storage: a chunked dataset with no chunks
// written): a clear error instead of an allocation failure or a wrapped-around size.
std::size_t element_count(const std::vector<hsize_t>& dims, std::size_t element_size,
                          const std::string& name, const std::string& where) {
  constexpr std::size_t kMaxBytes = std::size_t{16} << 30;
  std::size_t count = 1;
  for (hsize_t v : dims) {
    if (__builtin_mul_overflow(count, static_cast<std::size_t>(v), &count) ||
        count > kMaxBytes / std::max<std::size_t>(element_size, 1)) {
      throw DataError(fmt::format("{}: '{}' has shape {}, more than the {} GiB a dataset may hold",
                                  where, name, shape_text(dims), kMaxBytes >> 30));
    }
  }
  return count;
}

// attributes tandem reads are single values; an array attribute would overrun the buffer
void check_scalar_attribute(hid_t attribute, const char* name, const std::string& where) {
  Handle space(H5Aget_space(attribute), H5Sclose);
  if (H5Sget_simple_extent_npoints(space) != 1) {
    throw DataError(fmt::format("{}: attribute '{}' must be a single value", where, name));
  }
}

// A boolean attribute as tandem writes it (h5py's int8 enum) or as any integer: read in the
// file's own type, into a buffer of that type's size, so no conversion is needed.
bool read_flag(hid_t attribute, const char* name, const std::string& where) {
  check_scalar_attribute(attribute, name, where);
  Handle type(H5Aget_type(attribute), H5Tclose);
  const H5T_class_t kind = H5Tget_class(type);
  const std::size_t size = H5Tget_size(type);
  std::array<unsigned char, 16> bytes{};
  if ((kind != H5T_ENUM && kind != H5T_INTEGER) || size > bytes.size() ||
      H5Aread(attribute, type, bytes.data()) < 0) {
    throw DataError(fmt::format("{}: attribute '{}' must be a bool or an integer", where, name));
  }
  return std::any_of(bytes.begin(), bytes.begin() + static_cast<std::ptrdiff_t>(size),
                     [](unsigned char b) { return b != 0; });
}

std::string read_attr_string(hid_t loc, const char* name, const std::string& where) {
  if (H5Aexists(loc, name) <= 0)
    throw DataError(fmt::format("{}: missing attribute '{}'", where, name));
  Handle a(H5Aopen(loc, name, H5P_DEFAULT), H5Aclose);
  check_scalar_attribute(a, name, where);
  Handle type(H5Aget_type(a), H5Tclose);
  if (H5Tget_class(type) != H5T_STRING) {
    throw DataError(fmt::format("{}: attribute '{}' must be a string", where, name));
  }
  Handle memory(string_type(), H5Tclose);
  if (H5Tis_variable_str(type) > 0) {
    char* value = nullptr;
    check(H5Aread(a, memory, &value), std::string("reading attribute ") + name);
    std::string out = value ? value : "";
    H5free_memory(value);
    return out;
  }
  std::string out(H5Tget_size(type), '\0');
  check(H5Aread(a, type, out.data()), std::string("reading attribute ") + name);
  out.erase(std::find(out.begin(), out.end(), '\0'), out.end());
  return out;
}

double read_attr_double(hid_t loc, const char* name, const std::string& where) {
  if (H5Aexists(loc, name) <= 0)
    throw DataError(fmt::format("{}: missing attribute '{}'", where, name));
  Handle a(H5Aopen(loc, name, H5P_DEFAULT), H5Aclose);
  check_scalar_attribute(a, name, where);
  Handle type(H5Aget_type(a), H5Tclose);
  const H5T_class_t kind = H5Tget_class(type);
  double v = 0.0;
  if ((kind != H5T_FLOAT && kind != H5T_INTEGER) || H5Aread(a, H5T_NATIVE_DOUBLE, &v) < 0) {
    throw DataError(fmt::format("{}: attribute '{}' must be a number", where, name));
  }
  return v;
}

// names of the links in a group, in name order
std::vector<std::string> link_names(hid_t group) {
  H5G_info_t info;
  H5Gget_info(group, &info);
  std::vector<std::string> names;
  for (hsize_t i = 0; i < info.nlinks; ++i) {
    const ssize_t size =
        H5Lget_name_by_idx(group, ".", H5_INDEX_NAME, H5_ITER_INC, i, nullptr, 0, H5P_DEFAULT);
    std::string name(static_cast<std::size_t>(size), '\0');
    H5Lget_name_by_idx(group, ".", H5_INDEX_NAME, H5_ITER_INC, i, name.data(), name.size() + 1,
                       H5P_DEFAULT);
    names.push_back(std::move(name));
  }
  return names;
}

// Images are N x H x W x 3 uint8: HDF5 would convert other types to uint8 silently, clipping
// float pixels to 0 and 1.
void check_rgb8(hid_t d, const std::string& key, const std::string& where) {
  const std::vector<hsize_t> dims = dims_of(d);
  if (dims.size() != 4 || dims[3] != 3) {
    throw DataError(fmt::format("{}: image '{}' is {}, expected N x H x W x 3 (RGB)", where, key,
                                shape_text(dims)));
  }
  Handle type(H5Dget_type(d), H5Tclose);
  if (H5Tget_class(type) != H5T_INTEGER || H5Tget_size(type) != 1 ||
      H5Tget_sign(type) != H5T_SGN_NONE) {
    throw DataError(fmt::format("{}: image '{}' holds {}, expected uint8 RGB (0..255)", where, key,
                                type_text(type)));
  }
}

Handle open_dataset(hid_t loc, const std::string& name, const std::string& where) {
  if (H5Lexists(loc, name.c_str(), H5P_DEFAULT) <= 0) {
    throw DataError(fmt::format("{}: missing dataset '{}'", where, name));
  }
  Handle d(H5Dopen2(loc, name.c_str(), H5P_DEFAULT), H5Dclose);
  if (!d.valid()) throw DataError(fmt::format("{}: cannot open dataset '{}'", where, name));
  return d;
}

template <typename T>
std::vector<T> read_all(hid_t loc, const std::string& name, hid_t memory_type, std::size_t rank,
                        const std::string& where, std::vector<hsize_t>* dims_out = nullptr) {
  Handle d = open_dataset(loc, name, where);
  const std::vector<hsize_t> dims = dims_of(d);
  if (dims.size() != rank) {
    throw DataError(
        fmt::format("{}: '{}' must have {} dimensions, has {}", where, name, rank, dims.size()));
  }
  const std::size_t count = element_count(dims, sizeof(T), name, where);
  std::vector<T> values(count);
  if (count > 0)
    check(H5Dread(d, memory_type, H5S_ALL, H5S_ALL, H5P_DEFAULT, values.data()), "reading " + name);
  if (dims_out) *dims_out = dims;
  return values;
}

std::vector<std::string> read_strings(hid_t loc, const std::string& name,
                                      const std::string& where) {
  Handle d = open_dataset(loc, name, where);
  Handle type(H5Dget_type(d), H5Tclose);
  const std::vector<hsize_t> dims = dims_of(d);
  if (dims.size() > 1) {
    throw DataError(fmt::format("{}: '{}' must be a string or a list of strings, has shape {}",
                                where, name, shape_text(dims)));
  }
  if (H5Tget_class(type) != H5T_STRING) {
    throw DataError(fmt::format("{}: '{}' must hold strings", where, name));
  }
  const std::size_t n = element_count(dims, H5Tget_size(type), name, where);
  std::vector<std::string> out;
  if (H5Tis_variable_str(type) > 0) {
    Handle memory(string_type(), H5Tclose);
    std::vector<char*> values(n, nullptr);
    if (n > 0)
      check(H5Dread(d, memory, H5S_ALL, H5S_ALL, H5P_DEFAULT, values.data()), "reading " + name);
    for (char* v : values) {
      out.emplace_back(v ? v : "");
      H5free_memory(v);
    }
  } else {
    const std::size_t size = H5Tget_size(type);
    std::vector<char> buffer(n * size);
    if (n > 0)
      check(H5Dread(d, type, H5S_ALL, H5S_ALL, H5P_DEFAULT, buffer.data()), "reading " + name);
    for (std::size_t i = 0; i < n; ++i) {
      std::string s(buffer.data() + i * size, size);
      s.erase(std::find(s.begin(), s.end(), '\0'), s.end());
      out.push_back(s);
    }
  }
  return out;
}

std::map<std::string, int> codes_from(const std::string& json, const std::string& where) {
  std::map<std::string, int> codes;
  try {
    const nlohmann::json parsed = nlohmann::json::parse(json);
    for (auto it = parsed.begin(); it != parsed.end(); ++it)
      codes[it.key()] = it.value().get<int>();
  } catch (const nlohmann::json::exception& e) {
    throw DataError(
        fmt::format("{}: phase names are not a JSON object of codes ({})", where, e.what()));
  }
  return codes;
}

}  // namespace

DatasetWriter::DatasetWriter(const std::filesystem::path& path, const DatasetInfo& info,
                             bool overwrite)
    : path_(path), partial_(path.string() + ".partial") {
  quiet();
  std::error_code ec;
  if (!overwrite && std::filesystem::exists(path_, ec)) {
    throw DataError(
        fmt::format("{}: the file exists; choose another output or pass --overwrite to replace it",
                    path_.string()));
  }
  if (!overwrite && std::filesystem::exists(partial_, ec)) {
    throw DataError(fmt::format(
        "{}: an interrupted recording is there (its finished episodes open in h5py); move it "
        "away or pass --overwrite to discard it",
        partial_.string()));
  }
  file_ = H5Fcreate(partial_.c_str(), overwrite ? H5F_ACC_TRUNC : H5F_ACC_EXCL, H5P_DEFAULT,
                    H5P_DEFAULT);
  if (file_ < 0) {
    throw DataError(
        fmt::format("{}: cannot create the dataset file (is the folder writable?)", path.string()));
  }
  Handle data = group(file_, "data");
  attr_string(data, "task", info.task);
  attr_number(data, "fps", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, info.fps);
  attr_string(data, "tandem_version", TANDEM_VERSION);
  attr_string(data, "env_args", info.env_config_json);  // robomimic's name for the env config
  attr_string(data, "phase_names", codes_json(info.phase_codes).dump());
  attr_string(data, "robot_phase_names", codes_json(info.robot_phase_codes).dump());
  attr_number(data, "total", H5T_STD_I64LE, H5T_NATIVE_INT64, std::int64_t{0});
  H5Fflush(file_, H5F_SCOPE_GLOBAL);
}

DatasetWriter::~DatasetWriter() {
  if (file_ >= 0) H5Fclose(file_);  // the .partial file keeps every completed episode
}

void DatasetWriter::append(const EpisodeRecord& e, Split split) {
  e.validate();
  const std::string name = fmt::format("demo_{}", count_);
  Handle data(H5Gopen2(file_, "data", H5P_DEFAULT), H5Gclose);
  Handle demo = group(data, name);
  const hsize_t n = e.size();
  dataset(demo, "timestamps", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, {n}, e.timestamps.data());
  dataset(demo, "actions", H5T_IEEE_F32LE, H5T_NATIVE_FLOAT,
          {n, static_cast<hsize_t>(e.actions.cols())}, e.actions.data());
  dataset(demo, "phase", H5T_STD_I32LE, H5T_NATIVE_INT32, {n}, e.phase.data());
  dataset(demo, "robot_phase", H5T_STD_I32LE, H5T_NATIVE_INT32, {n}, e.robot_phase.data());
  scalar_string(demo, "events", e.events_json);
  Handle obs = group(demo, "obs");
  for (const auto& [key, m] : e.obs) {
    dataset(obs, key, H5T_IEEE_F32LE, H5T_NATIVE_FLOAT, {n, static_cast<hsize_t>(m.cols())},
            m.data());
  }
  for (const auto& [key, images] : e.images) {
    dataset(obs, key, H5T_STD_U8LE, H5T_NATIVE_UINT8,
            {n, static_cast<hsize_t>(images.height), static_cast<hsize_t>(images.width), 3},
            images.pixels.data(), true);
  }
  if (!e.info.empty()) {
    Handle info = group(demo, "info");
    for (const auto& [key, m] : e.info) {
      dataset(info, key, H5T_IEEE_F32LE, H5T_NATIVE_FLOAT, {n, static_cast<hsize_t>(m.cols())},
              m.data());
    }
  }
  attr_number(demo, "num_samples", H5T_STD_I64LE, H5T_NATIVE_INT64, static_cast<std::int64_t>(n));
  attr_string(demo, "task", e.task);
  attr_string(demo, "profile", e.profile);
  attr_string(demo, "collaborator", e.collaborator_json);
  attr_number(demo, "seed", H5T_STD_U64LE, H5T_NATIVE_UINT64, e.seed);
  attr_bool(demo, "success", e.success);
  attr_number(demo, "progress", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, e.progress);
  names_.emplace_back(name, split);
  frames_ += static_cast<std::int64_t>(n);
  ++count_;
  H5Fflush(file_, H5F_SCOPE_GLOBAL);
}

void DatasetWriter::close(int valid_every) {
  if (file_ < 0) return;
  std::vector<std::string> train;
  std::vector<std::string> valid;
  for (std::size_t i = 0; i < names_.size(); ++i) {
    const auto& [name, split] = names_[i];
    const bool is_valid = split == Split::by_position
                              ? valid_every > 0 && i % static_cast<std::size_t>(valid_every) ==
                                                       static_cast<std::size_t>(valid_every - 1)
                              : split == Split::valid;
    (is_valid ? valid : train).push_back(name);
  }
  {
    Handle mask = group(file_, "mask");
    strings(mask, "train", train);
    strings(mask, "valid", valid);
    Handle data(H5Gopen2(file_, "data", H5P_DEFAULT), H5Gclose);
    Handle total(H5Aopen(data, "total", H5P_DEFAULT), H5Aclose);
    check(H5Awrite(total, H5T_NATIVE_INT64, &frames_), "writing attribute total");
  }
  const herr_t closed = H5Fclose(file_);
  file_ = -1;
  if (closed < 0) throw DataError(fmt::format("{}: closing the dataset failed", partial_.string()));
  sync_to_disk(partial_);
  std::error_code ec;
  std::filesystem::rename(partial_, path_, ec);
  if (ec) {
    throw DataError(fmt::format("{}: cannot rename {} into place: {}", path_.string(),
                                partial_.string(), ec.message()));
  }
  sync_to_disk(path_.has_parent_path() ? path_.parent_path() : std::filesystem::path("."));
}

Dataset::Dataset(const std::filesystem::path& path) : path_(path) {
  quiet();
  const std::string where = path.string();
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) {
    throw DataError(where + (ec ? ": cannot be read: " + ec.message() : ": no such file"));
  }
  if (H5Fis_hdf5(path.c_str()) <= 0) throw DataError(where + ": not an HDF5 file");
  file_ = H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
  if (file_ < 0) throw DataError(where + ": cannot open the HDF5 file");
  if (H5Lexists(file_, "data", H5P_DEFAULT) <= 0) {
    H5Fclose(file_);
    file_ = -1;
    throw DataError(where + ": no /data group (expected robomimic's layout: /data/demo_<i>)");
  }
  try {
    Handle data(H5Gopen2(file_, "data", H5P_DEFAULT), H5Gclose);
    info_.task = read_attr_string(data, "task", where + ": /data");
    info_.fps = read_attr_double(data, "fps", where + ": /data");
    if (H5Aexists(data, "env_args") > 0)
      info_.env_config_json = read_attr_string(data, "env_args", where);
    if (H5Aexists(data, "phase_names") > 0) {
      info_.phase_codes = codes_from(read_attr_string(data, "phase_names", where), where);
    }
    if (H5Aexists(data, "robot_phase_names") > 0) {
      info_.robot_phase_codes =
          codes_from(read_attr_string(data, "robot_phase_names", where), where);
    }
    std::vector<std::pair<int, std::string>> numbered;
    for (const std::string& name : link_names(data)) {
      if (name.rfind("demo_", 0) == 0) {
        int index = -1;
        if (std::sscanf(name.c_str() + 5, "%d", &index) == 1) numbered.emplace_back(index, name);
      }
    }
    std::sort(numbered.begin(), numbered.end());
    for (auto& [index, name] : numbered) demos_.push_back(name);
  } catch (...) {
    H5Fclose(file_);
    file_ = -1;
    throw;
  }
}

Dataset::~Dataset() {
  if (file_ >= 0) H5Fclose(file_);
}

bool Dataset::has_masks() const { return H5Lexists(file_, "mask", H5P_DEFAULT) > 0; }

std::vector<std::string> Dataset::mask(const std::string& name) const {
  const std::string where = path_.string() + ": /mask";
  if (!has_masks()) throw DataError(where + " is missing");
  Handle mask(H5Gopen2(file_, "mask", H5P_DEFAULT), H5Gclose);
  return read_strings(mask, name, where);
}

EpisodeRecord Dataset::read(const std::string& demo, bool with_images) const {
  const std::string where = fmt::format("{}: /data/{}", path_.string(), demo);
  Handle data(H5Gopen2(file_, "data", H5P_DEFAULT), H5Gclose);
  if (H5Lexists(data, demo.c_str(), H5P_DEFAULT) <= 0) throw DataError(where + " does not exist");
  Handle g(H5Gopen2(data, demo.c_str(), H5P_DEFAULT), H5Gclose);
  EpisodeRecord e;
  e.timestamps = read_all<double>(g, "timestamps", H5T_NATIVE_DOUBLE, 1, where);
  const std::size_t n = e.timestamps.size();
  std::vector<hsize_t> dims;
  const std::vector<float> actions =
      read_all<float>(g, "actions", H5T_NATIVE_FLOAT, 2, where, &dims);
  if (dims[1] != kStateDim) {
    throw DataError(
        fmt::format("{}: 'actions' is {} x {}, expected N x {} (x, y, z, qx, qy, qz, "
                    "qw, gripper)",
                    where, dims[0], dims[1], kStateDim));
  }
  e.actions = Eigen::Map<const FrameMatrix>(actions.data(), static_cast<Eigen::Index>(dims[0]),
                                            static_cast<Eigen::Index>(dims[1]));
  e.phase = read_all<std::int32_t>(g, "phase", H5T_NATIVE_INT32, 1, where);
  if (H5Lexists(g, "robot_phase", H5P_DEFAULT) > 0) {
    e.robot_phase = read_all<std::int32_t>(g, "robot_phase", H5T_NATIVE_INT32, 1, where);
  } else {
    e.robot_phase.assign(n, -1);
  }
  if (H5Lexists(g, "events", H5P_DEFAULT) > 0) {
    const std::vector<std::string> events = read_strings(g, "events", where);
    if (events.size() != 1) {
      throw DataError(fmt::format("{}: 'events' must be one JSON string, has {} strings", where,
                                  events.size()));
    }
    e.events_json = events.front();
  }
  Handle obs(H5Gopen2(g, "obs", H5P_DEFAULT), H5Gclose);
  if (!obs.valid()) throw DataError(where + ": missing group 'obs'");
  for (const std::string& key : link_names(obs)) {
    Handle d = open_dataset(obs, key, where + "/obs");
    const std::vector<hsize_t> kd = dims_of(d);
    if (kd.size() == 4) {
      check_rgb8(d, key, where + "/obs");
      if (!with_images) continue;
      ImageSeries s;
      s.height = static_cast<int>(kd[1]);
      s.width = static_cast<int>(kd[2]);
      s.pixels = read_all<std::uint8_t>(obs, key, H5T_NATIVE_UINT8, 4, where + "/obs");
      e.images[key] = std::move(s);
    } else {
      const std::vector<float> v =
          read_all<float>(obs, key, H5T_NATIVE_FLOAT, 2, where + "/obs", &dims);
      e.obs[key] = Eigen::Map<const FrameMatrix>(v.data(), static_cast<Eigen::Index>(dims[0]),
                                                 static_cast<Eigen::Index>(dims[1]));
    }
  }
  if (H5Lexists(g, "info", H5P_DEFAULT) > 0) {
    Handle info(H5Gopen2(g, "info", H5P_DEFAULT), H5Gclose);
    for (const std::string& key : link_names(info)) {
      const std::vector<float> v =
          read_all<float>(info, key, H5T_NATIVE_FLOAT, 2, where + "/info", &dims);
      e.info[key] = Eigen::Map<const FrameMatrix>(v.data(), static_cast<Eigen::Index>(dims[0]),
                                                  static_cast<Eigen::Index>(dims[1]));
    }
  }
  e.task = read_attr_string(g, "task", where);
  e.profile = read_attr_string(g, "profile", where);
  // files recorded before populations existed have no parameters
  if (H5Aexists(g, "collaborator") > 0)
    e.collaborator_json = read_attr_string(g, "collaborator", where);
  e.progress = read_attr_double(g, "progress", where);
  {
    Handle a(H5Aopen(g, "seed", H5P_DEFAULT), H5Aclose);
    if (a.valid()) {
      check_scalar_attribute(a, "seed", where);
      Handle type(H5Aget_type(a), H5Tclose);
      if (H5Tget_class(type) != H5T_INTEGER || H5Aread(a, H5T_NATIVE_UINT64, &e.seed) < 0)
        throw DataError(fmt::format("{}: attribute 'seed' must be an unsigned integer", where));
    }
    Handle s(H5Aopen(g, "success", H5P_DEFAULT), H5Aclose);
    e.success = s.valid() && read_flag(s, "success", where);
  }
  try {
    e.validate();
  } catch (const DataError& error) {
    throw DataError(fmt::format("{}: {}", where, error.what()));
  }
  return e;
}

namespace {

// /data/<demo>/obs/<key>, checked to be an RGB uint8 image series
Handle open_images(hid_t file, const std::string& path, const std::string& demo,
                   const std::string& key) {
  const std::string where = fmt::format("{}: /data/{}/obs", path, demo);
  const std::string name = fmt::format("data/{}/obs", demo);
  if (H5Lexists(file, "data", H5P_DEFAULT) <= 0 ||
      H5Lexists(file, fmt::format("data/{}", demo).c_str(), H5P_DEFAULT) <= 0 ||
      H5Lexists(file, name.c_str(), H5P_DEFAULT) <= 0) {
    throw DataError(fmt::format("{} does not exist", where));
  }
  Handle obs(H5Gopen2(file, name.c_str(), H5P_DEFAULT), H5Gclose);
  if (H5Lexists(obs, key.c_str(), H5P_DEFAULT) <= 0) {
    throw DataError(fmt::format("{}: /data/{}: missing image key \"{}\" that the config needs",
                                path, demo, key));
  }
  Handle d = open_dataset(obs, key, where);
  check_rgb8(d, key, where);
  return d;
}

}  // namespace

ImageShape Dataset::image_shape(const std::string& demo, const std::string& key) const {
  const Handle d = open_images(file_, path_.string(), demo, key);
  const std::vector<hsize_t> dims = dims_of(d);
  return {static_cast<int>(dims[0]), static_cast<int>(dims[1]), static_cast<int>(dims[2])};
}

void Dataset::read_image_frame(const std::string& demo, const std::string& key, int frame,
                               std::uint8_t* out) const {
  const Handle d = open_images(file_, path_.string(), demo, key);
  const std::vector<hsize_t> dims = dims_of(d);
  if (frame < 0 || static_cast<hsize_t>(frame) >= dims[0]) {
    throw DataError(fmt::format("{}: /data/{}/obs/{} has {} frames, frame {} was asked for",
                                path_.string(), demo, key, dims[0], frame));
  }
  const std::array<hsize_t, 4> start{static_cast<hsize_t>(frame), 0, 0, 0};
  const std::array<hsize_t, 4> count{1, dims[1], dims[2], 3};
  Handle file_space(H5Dget_space(d), H5Sclose);
  check(
      H5Sselect_hyperslab(file_space, H5S_SELECT_SET, start.data(), nullptr, count.data(), nullptr),
      "selecting a frame of " + key);
  const hsize_t bytes = dims[1] * dims[2] * 3;
  Handle memory_space(H5Screate_simple(1, &bytes, nullptr), H5Sclose);
  check(H5Dread(d, H5T_NATIVE_UINT8, memory_space, file_space, H5P_DEFAULT, out),
        "reading a frame of " + key);
}

namespace {

// the cameras of a demo and their frame size, for the check that every merged demo has the same
std::map<std::string, std::pair<int, int>> cameras_of(const EpisodeRecord& e) {
  std::map<std::string, std::pair<int, int>> cameras;
  for (const auto& [key, images] : e.images) cameras[key] = {images.height, images.width};
  return cameras;
}

std::string describe(const std::map<std::string, std::pair<int, int>>& cameras) {
  if (cameras.empty()) return "no cameras";
  std::vector<std::string> parts;
  for (const auto& [key, size] : cameras)
    parts.push_back(fmt::format("{} {} x {}", key, size.first, size.second));
  return fmt::format("{}", fmt::join(parts, ", "));
}

// throws when `b`'s file-level metadata differs from `a`'s in what training and rollouts rely on
void check_same_kind(const Dataset& a, const Dataset& b) {
  const auto differ = [&](const std::string& field, const std::string& va, const std::string& vb) {
    throw DataError(fmt::format(
        "{} and {} cannot be merged: /data attribute '{}' differs ({} vs {}); merge recordings "
        "of one task made with the same settings",
        a.path().string(), b.path().string(), field, va, vb));
  };
  const DatasetInfo& x = a.info();
  const DatasetInfo& y = b.info();
  if (x.task != y.task) differ("task", x.task, y.task);
  if (x.fps != y.fps) differ("fps", fmt::format("{}", x.fps), fmt::format("{}", y.fps));
  if (nlohmann::json::parse(x.env_config_json) != nlohmann::json::parse(y.env_config_json))
    differ("env_args", x.env_config_json, y.env_config_json);
  if (x.phase_codes != y.phase_codes)
    differ("phase_names", codes_json(x.phase_codes).dump(), codes_json(y.phase_codes).dump());
  if (x.robot_phase_codes != y.robot_phase_codes) {
    differ("robot_phase_names", codes_json(x.robot_phase_codes).dump(),
           codes_json(y.robot_phase_codes).dump());
  }
}

// appends every demo of `sources` to `writer`, checking that all have the first demo's cameras
void append_all(const std::vector<std::unique_ptr<Dataset>>& sources, DatasetWriter& writer,
                int total, const MergeOptions& options) {
  int done = 0;
  std::map<std::string, std::pair<int, int>> cameras;
  std::string first_demo;
  for (const auto& source : sources) {
    // an interrupted recording's demos are split by their place in the merged file
    const bool masked = source->has_masks();
    const std::vector<std::string> valid =
        masked ? source->mask("valid") : std::vector<std::string>{};
    for (const std::string& demo : source->demos()) {
      const EpisodeRecord e = source->read(demo, true);
      const std::string where = fmt::format("{}: /data/{}", source->path().string(), demo);
      if (first_demo.empty()) {
        cameras = cameras_of(e);
        first_demo = where;
      } else if (cameras_of(e) != cameras) {
        throw DataError(
            fmt::format("{} has {}, but {} has {}: a merged dataset needs one set of "
                        "cameras at one image size",
                        where, describe(cameras_of(e)), first_demo, describe(cameras)));
      }
      const bool is_valid = std::find(valid.begin(), valid.end(), demo) != valid.end();
      if (e.success || !options.successful_only) {
        writer.append(e, !masked    ? DatasetWriter::Split::by_position
                         : is_valid ? DatasetWriter::Split::valid
                                    : DatasetWriter::Split::train);
      }
      if (options.on_demo) options.on_demo(++done, total);
    }
  }
}

}  // namespace

int merge_datasets(const std::vector<std::filesystem::path>& inputs,
                   const std::filesystem::path& out, const MergeOptions& options) {
  if (inputs.empty()) throw DataError(out.string() + ": no datasets to merge");
  std::vector<std::unique_ptr<Dataset>> sources;
  int total = 0;
  // the writer replaces `out` and writes `<out>.partial`: neither may be an input
  const std::filesystem::path partial = out.string() + ".partial";
  for (const std::filesystem::path& input : inputs) {
    for (const std::filesystem::path& written : {out, partial}) {
      std::error_code ec;
      if (std::filesystem::exists(written, ec) && std::filesystem::equivalent(input, written, ec)) {
        throw DataError(
            fmt::format("{}: the merge would write over its input {}; choose another output file",
                        out.string(), input.string()));
      }
    }
    sources.push_back(std::make_unique<Dataset>(input));
    check_same_kind(*sources.front(), *sources.back());
    total += static_cast<int>(sources.back()->demos().size());
  }
  auto writer = std::make_unique<DatasetWriter>(out, sources.front()->info(), options.overwrite);
  try {
    append_all(sources, *writer, total, options);
    if (writer->episodes() == 0) {
      throw DataError(
          fmt::format("{}: none of the {} demos completed (idle trials never do); merge without "
                      "--successful-only",
                      out.string(), total));
    }
  } catch (...) {
    // the inputs are intact: a half-merged file would only block the next try
    writer.reset();
    std::error_code ec;
    std::filesystem::remove(partial, ec);
    throw;
  }
  writer->close();
  return writer->episodes();
}

}  // namespace tandem
