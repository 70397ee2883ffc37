#pragma once
// Runs the Python reference implementations (numpy, scipy, sklearn) for the tests.

#include <Eigen/Core>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>

namespace tandem::test {

/// Runs tests/oracles/oracle.py with `request` ({"op": ...}) under Debian's /usr/bin/python3 and
/// returns its JSON answer. Throws std::runtime_error when the oracle cannot run: a missing oracle
/// fails the test, it never skips it.
nlohmann::json run_oracle(const nlohmann::json& request);

/// Runs `script` (a Python file and leading arguments) under Debian's /usr/bin/python3 with two
/// more arguments, a request file holding `request` and the answer file it writes, and returns
/// the answer. Throws std::runtime_error with `hint` and the script's output when it fails.
nlohmann::json run_python_json(const std::string& script, const nlohmann::json& request,
                               const std::string& hint);
/// Rows of a matrix as a JSON list of lists.
nlohmann::json to_json_rows(const Eigen::MatrixXd& m);

/// A JSON list of lists as a matrix.
Eigen::MatrixXd matrix_from_json(const nlohmann::json& rows);

/// Runs the tandem binary with `args` (a shell-quoted string), returning exit code and output
/// (stdout and stderr together).
struct CliResult {
  int exit_code;
  std::string output;
};
CliResult run_cli(const std::string& args);

/// A fresh, empty folder under the system temp folder for one test; removed with everything in
/// it when the test program exits, unless TANDEM_KEEP_TEST_DIRS is set (to look at a failure).
std::string temp_dir();

/// The whole text of `file` (empty when it cannot be read).
std::string read_text(const std::filesystem::path& file);

}  // namespace tandem::test
