#pragma once
// The exception hierarchy: every error tandem throws at an API boundary derives from tandem::Error.

#include <stdexcept>
#include <string>

namespace tandem {

/// Base of every exception tandem throws; catch this to handle them all.
class Error : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// A configuration value is out of range or inconsistent (names the field and the valid range).
class ConfigError : public Error {
 public:
  using Error::Error;
};

/// An input file or in-memory data set is malformed (names the file, line or field, and the shape
/// that was expected).
class DataError : public Error {
 public:
  using Error::Error;
};

/// A command cannot be made safe (for example the executor was started from a non-finite state).
class SafetyError : public Error {
 public:
  using Error::Error;
};

/// A message from a network peer is malformed or does not fit the policy (names the key, the
/// shape or dtype that was expected, and what arrived).
class ProtocolError : public Error {
 public:
  using Error::Error;
};

}  // namespace tandem
