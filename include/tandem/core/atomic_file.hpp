#pragma once
// Writing files so that a crash never leaves a half-written result behind.

#include <filesystem>
#include <string_view>

namespace tandem {

/// Writes `content` to `path` through a temporary file in the same folder and a rename, creating
/// missing parent folders; the file and the folder are flushed to disk before it returns. Throws
/// tandem::Error naming the path when any step fails.
void write_file_atomic(const std::filesystem::path& path, std::string_view content);

/// Flushes a file or a folder (its entries: renames and new files) to disk with fsync. Throws
/// tandem::Error naming the path when it cannot be opened or flushed.
void sync_to_disk(const std::filesystem::path& path);

}  // namespace tandem
