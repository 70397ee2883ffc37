#include "oracle.hpp"

#include <sys/wait.h>

#include <array>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <stdexcept>
#include <system_error>
#include <vector>

namespace tandem::test {

namespace {
// Every test program makes dozens of folders (checkpoints, HDF5 files, study results); without
// this each `make test` left ~150 of them, half a gigabyte over a few runs.
class TempDirs {
 public:
  TempDirs(const TempDirs&) = delete;
  TempDirs& operator=(const TempDirs&) = delete;
  static TempDirs& instance() {
    static TempDirs dirs;
    return dirs;
  }
  std::string make() {
    std::string pattern = (std::filesystem::temp_directory_path() / "tandem-test-XXXXXX").string();
    const std::lock_guard lock(mutex_);
    if (::mkdtemp(pattern.data()) == nullptr) throw std::runtime_error("mkdtemp failed");
    made_.push_back(pattern);
    return pattern;
  }
  ~TempDirs() {
    if (std::getenv("TANDEM_KEEP_TEST_DIRS") != nullptr) return;
    std::error_code ignored;
    for (const std::string& dir : made_) std::filesystem::remove_all(dir, ignored);
  }

 private:
  TempDirs() = default;
  std::mutex mutex_;
  std::vector<std::string> made_;
};
}  // namespace

std::string temp_dir() { return TempDirs::instance().make(); }

namespace {
CliResult run_shell(const std::string& command) {
  FILE* pipe = ::popen((command + " 2>&1").c_str(), "r");
  if (pipe == nullptr) throw std::runtime_error("popen failed for: " + command);
  std::string output;
  std::array<char, 4096> buffer{};
  std::size_t n = 0;
  while ((n = std::fread(buffer.data(), 1, buffer.size(), pipe)) > 0)
    output.append(buffer.data(), n);
  const int status = ::pclose(pipe);
  return {WIFEXITED(status) ? WEXITSTATUS(status) : -1, output};
}
}  // namespace

nlohmann::json run_python_json(const std::string& script, const nlohmann::json& request,
                               const std::string& hint) {
  const std::filesystem::path dir = temp_dir();
  const auto in = dir / "request.json";
  const auto out = dir / "answer.json";
  std::ofstream(in) << request.dump();
  const CliResult r =
      run_shell(std::string(TANDEM_PYTHON) + " " + script + " " + in.string() + " " + out.string());
  if (r.exit_code != 0) throw std::runtime_error(script + " failed (" + hint + "):\n" + r.output);
  std::ifstream answer(out);
  nlohmann::json result = nlohmann::json::parse(answer);
  std::filesystem::remove_all(dir);
  return result;
}

nlohmann::json run_oracle(const nlohmann::json& request) {
  return run_python_json(std::string(TANDEM_ORACLE_DIR) + "/oracle.py", request,
                         "is " + std::string(TANDEM_PYTHON) +
                             " with numpy, scipy and sklearn installed? run scripts/install-deps");
}

nlohmann::json to_json_rows(const Eigen::MatrixXd& m) {
  nlohmann::json rows = nlohmann::json::array();
  for (Eigen::Index i = 0; i < m.rows(); ++i) {
    nlohmann::json row = nlohmann::json::array();
    for (Eigen::Index j = 0; j < m.cols(); ++j) row.push_back(m(i, j));
    rows.push_back(row);
  }
  return rows;
}

Eigen::MatrixXd matrix_from_json(const nlohmann::json& rows) {
  if (rows.empty()) return {};
  Eigen::MatrixXd m(static_cast<Eigen::Index>(rows.size()),
                    static_cast<Eigen::Index>(rows[0].size()));
  for (std::size_t i = 0; i < rows.size(); ++i) {
    for (std::size_t j = 0; j < rows[i].size(); ++j) {
      m(static_cast<Eigen::Index>(i), static_cast<Eigen::Index>(j)) = rows[i][j].get<double>();
    }
  }
  return m;
}

CliResult run_cli(const std::string& args) {
  return run_shell(std::string(TANDEM_CLI) + " " + args);
}

std::string read_text(const std::filesystem::path& file) {
  std::ifstream in(file);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

}  // namespace tandem::test
