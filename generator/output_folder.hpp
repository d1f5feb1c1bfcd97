// Writing the generated files into the output folder, and the temporary folders on the way.
#pragma once

#include <filesystem>
#include <string>

#include "diagnostics.hpp"
#include "emit_model.hpp"

namespace nmpcgen {

// The checks of an output folder that need no generated file: the path is not empty and names a folder
// (not "." or "/"); if it exists, it is a folder (not a symbolic link to one) owned by the current user.
bool check_output_path(const std::string& out_dir, Diagnostics& diag);

// Writes the files into out_dir: all of them or none. They go to a new uniquely named folder beside
// out_dir, which then takes out_dir's place in one rename (an atomic exchange with the old folder where
// the file system supports it); the old folder is removed afterwards. Concurrent runs for the same
// out_dir take turns through a lock on the file ".<folder name>.nmpcgen-lock" beside it (left in place),
// so the folder always holds exactly one run's files. Refused (nothing written): check_output_path's
// problems, and files in out_dir that nmpcgen did not write.
bool write_files(const FileSet& files, const std::string& out_dir, Diagnostics& diag);

// A new, uniquely named folder that is removed with everything in it when this object is destroyed
// (unless released), and by the out-of-memory exit.
class TemporaryFolder {
public:
    // Creates prefix + six random characters (mkdtemp); on failure path() is empty and error() says why.
    explicit TemporaryFolder(const std::string& prefix);
    ~TemporaryFolder();
    TemporaryFolder(const TemporaryFolder&) = delete;
    TemporaryFolder& operator=(const TemporaryFolder&) = delete;
    const std::filesystem::path& path() const { return path_; }
    const std::string& error() const { return error_; }
    // The folder is no longer this object's to remove (it became the output).
    void release();

private:
    std::filesystem::path path_;
    std::string error_;
};

// From here on, an allocation that fails ends the process with "nmpcgen: out of memory" and exit code 2,
// after removing the live temporary folders: unwinding from std::bad_alloc can itself need memory (the
// JSON library's destructors allocate) and would end in std::terminate.
void install_out_of_memory_exit();
[[noreturn]] void exit_out_of_memory();

}  // namespace nmpcgen
