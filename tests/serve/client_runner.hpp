#pragma once
// Runs tests/serve/openpi_client.py (an openpi-protocol client on Debian's python3-msgpack and
// python3-websocket) and returns its JSON answer.

#include <nlohmann/json.hpp>
#include <string>

#include "oracle.hpp"

namespace tandem::test {

/// The client's answer for `test_case` with `request`; throws when the client fails (a missing
/// client fails the test, it never skips it).
inline nlohmann::json run_client(const std::string& test_case, const nlohmann::json& request) {
  return run_python_json(std::string(TANDEM_SERVE_CLIENT) + " " + test_case, request,
                         "are python3-msgpack and python3-websocket installed? run "
                         "scripts/install-deps");
}

}  // namespace tandem::test
