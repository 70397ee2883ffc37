#pragma once
// Writing files so that a crash never leaves a half-written result behind.

#include <filesystem>
#include <string_view>

namespace tandem {

/// Writes `content` to `path` through a temporary file in the same folder and a rename, creating
/// missing parent folders. Throws tandem::Error naming the path when any step fails.
void write_file_atomic(const std::filesystem::path& path, std::string_view content);

}  // namespace tandem
