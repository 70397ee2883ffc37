#pragma once
// Runs tests/serve/openpi_client.py (an openpi-protocol client on Debian's python3-msgpack and
// python3-websocket) and returns its JSON answer.

#include <cstdlib>
#include <fstream>
#include <nlohmann/json.hpp>
#include <stdexcept>
#include <string>

#include "oracle.hpp"

namespace tandem::test {

/// The client's answer for `test_case` with `request`; throws when the client fails (a missing
/// client fails the test, it never skips it).
inline nlohmann::json run_client(const std::string& test_case, const nlohmann::json& request) {
  const std::string dir = temp_dir();
  const std::string in = dir + "/request.json", out = dir + "/result.json";
  std::ofstream(in) << request.dump();
  const std::string command = std::string(TANDEM_PYTHON) + " " + TANDEM_SERVE_CLIENT + " " +
                              test_case + " " + in + " " + out + " > " + dir + "/log.txt 2>&1";
  if (std::system(command.c_str()) != 0) {
    std::ifstream log(dir + "/log.txt");
    const std::string text((std::istreambuf_iterator<char>(log)), std::istreambuf_iterator<char>());
    throw std::runtime_error("openpi_client.py " + test_case + " failed:\n" + text);
  }
  std::ifstream result(out);
  return nlohmann::json::parse(result);
}

}  // namespace tandem::test
