// The nmpcgen command against hostile or careless use: the output folder holds exactly one run's files
// whatever runs at the same time, resource limits end in a message, and verify leaves nothing behind.
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>
#include <string>

#include <sys/wait.h>
#include <unistd.h>

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

const std::string kBinary = NMPCGEN_BINARY;
const std::string kHcci = std::string(NMPCGEN_SOURCE_DIR) + "/specs/hcci.json";

std::string text_of(const fs::path& p) {
    std::ifstream f(p, std::ios::binary);
    std::ostringstream ss;
    ss << f.rdbuf();
    return ss.str();
}

// A new empty folder for one test, removed when the test ends.
struct Scratch {
    fs::path dir;
    explicit Scratch(const std::string& name)
        : dir(fs::temp_directory_path() / ("nmpcgen_hardening_" + name + "_" + std::to_string(::getpid()))) {
        fs::remove_all(dir);
        fs::create_directories(dir);
    }
    ~Scratch() { fs::remove_all(dir); }
    std::string operator/(const std::string& name) const { return (dir / name).string(); }
};

struct Outcome {
    int code;            // exit code, or 128 + signal
    std::string output;  // stdout and stderr
};

// Runs a shell script (with the nmpcgen binary as $NMPCGEN), its output collected in a file of `s`.
Outcome sh(const Scratch& s, const std::string& script) {
    const std::string log = s / "sh.log";
    const std::string cmd = "NMPCGEN='" + kBinary + "'; export NMPCGEN; (" + script + ") > '" + log + "' 2>&1";
    const int status = std::system(cmd.c_str());
    return {WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status), text_of(log)};
}

// The files of a folder and their contents.
std::map<std::string, std::string> folder_contents(const fs::path& dir) {
    std::map<std::string, std::string> files;
    for (const auto& e : fs::directory_iterator(dir)) files[e.path().filename().string()] = text_of(e.path());
    return files;
}

// The HCCI spec under another name: its files have other names and other contents.
void write_renamed_hcci(const std::string& path, const std::string& name) {
    json spec = json::parse(text_of(kHcci));
    spec["name"] = name;
    std::ofstream(path) << spec.dump();
}

}  // namespace

TEST(OutputFolder, ConcurrentRunsIntoOneFolderLeaveOneSpecsCompleteFileSet) {
    // 8 runs at once, alternating two specs, into the same folder, four times over: every run succeeds,
    // and afterwards the folder holds exactly the files of one of the two specs, as each generates alone
    const Scratch s("concurrent");
    write_renamed_hcci(s / "a.json", "alpha");
    write_renamed_hcci(s / "b.json", "beta");
    ASSERT_EQ(sh(s, "$NMPCGEN generate " + s / "a.json" + " -o " + s / "ref_a" + " -q").code, 0);
    ASSERT_EQ(sh(s, "$NMPCGEN generate " + s / "b.json" + " -o " + s / "ref_b" + " -q").code, 0);
    const auto a = folder_contents(s / "ref_a"), b = folder_contents(s / "ref_b");
    for (int round = 0; round < 4; ++round) {
        const Outcome r = sh(s, "cd '" + s.dir.string() + "'; for i in 1 2 3 4 5 6 7 8; do "
                            "if [ $((i % 2)) = 0 ]; then spec=a.json; else spec=b.json; fi; "
                            "($NMPCGEN generate $spec -o out -q; echo $? > rc$i) & done; wait; cat rc*");
        EXPECT_EQ(r.output, "0\n0\n0\n0\n0\n0\n0\n0\n") << "round " << round;
        ASSERT_TRUE(fs::is_directory(s / "out")) << "round " << round;
        const auto out = folder_contents(s / "out");
        EXPECT_TRUE(out == a || out == b) << "round " << round << ": a folder mixing files of both specs ("
                                          << out.size() << " files)";
    }
    // no temporary folder is left beside the output, only the lock file
    for (const auto& e : fs::directory_iterator(s.dir)) {
        const std::string name = e.path().filename().string();
        if (name.rfind(".out.", 0) == 0) EXPECT_EQ(name, ".out.nmpcgen-lock");
    }
}

TEST(OutputFolder, AnEmptyOutputPathIsRefusedBeforeGenerating) {
    const Scratch s("empty_o");
    const Outcome r = sh(s, "cd '" + s.dir.string() + "'; $NMPCGEN generate " + kHcci + " -o ''");
    EXPECT_EQ(r.code, 1);
    EXPECT_EQ(r.output, kHcci + ": error: the output folder is an empty path\n" + kHcci + ": 1 error, nothing written\n");
    for (const auto& e : fs::directory_iterator(s.dir)) EXPECT_EQ(e.path().filename(), "sh.log");
}

TEST(OutputFolder, ASymbolicLinkIsNotReplaced) {
    // the link and the folder it points to stay as they are
    const Scratch s("symlink");
    ASSERT_EQ(sh(s, "$NMPCGEN generate " + kHcci + " -o " + s / "real" + " -q").code, 0);
    const auto before = folder_contents(s / "real");
    fs::create_directory_symlink(s / "real", s / "link");
    write_renamed_hcci(s / "other.json", "other");
    const Outcome r = sh(s, "$NMPCGEN generate " + s / "other.json" + " -o " + s / "link");
    EXPECT_EQ(r.code, 1);
    EXPECT_NE(r.output.find("error: output \"" + s / "link" + "\" is a symbolic link; refusing to replace it (give the folder it points to)"),
              std::string::npos) << r.output;
    EXPECT_TRUE(fs::is_symlink(s / "link"));
    EXPECT_EQ(folder_contents(s / "real"), before);
}

TEST(OutputFolder, AFolderOfAnotherUserIsNotReplaced) {
    if (::geteuid() != 0) GTEST_SKIP() << "needs root to give a folder to another user";
    const Scratch s("owner");
    ASSERT_EQ(sh(s, "$NMPCGEN generate " + kHcci + " -o " + s / "out" + " -q").code, 0);
    ASSERT_EQ(::chown((s / "out").c_str(), 65534, 65534), 0);
    const auto before = folder_contents(s / "out");
    const Outcome r = sh(s, "$NMPCGEN generate " + kHcci + " -o " + s / "out");
    EXPECT_EQ(r.code, 1);
    EXPECT_NE(r.output.find("error: output folder \"" + s / "out" + "\" belongs to another user (uid 65534); refusing to replace it"),
              std::string::npos) << r.output;
    EXPECT_EQ(folder_contents(s / "out"), before);
}

TEST(OutputFolder, AParentThatCannotBeCreatedIsNamedWithTheSystemsReason) {
    // (the message once read "cannot create …: Success", from an error code that was never set)
    const Scratch s("parent");
    std::ofstream(s / "file") << "x";
    const Outcome r = sh(s, "$NMPCGEN generate " + kHcci + " -o " + s / "file" + "/out");
    EXPECT_EQ(r.code, 1);
    EXPECT_NE(r.output.find("error: cannot create the folder \"" + s / "file" + "\": Not a directory"), std::string::npos) << r.output;
}

TEST(SpecFile, ADirectoryIsNamedAsSuch) {
    const Scratch s("dir_spec");
    const Outcome r = sh(s, "$NMPCGEN check " + s.dir.string());
    EXPECT_EQ(r.code, 1);
    EXPECT_EQ(r.output, s.dir.string() + ": error: cannot read spec file \"" + s.dir.string() + "\": it is a directory\n" +
                            s.dir.string() + ": 1 error, nothing written\n");
}

TEST(SpecFile, ASpecLargerThanTheLimitIsRefusedAndTheFlagRaisesIt) {
    // the HCCI spec followed by whitespace up to 1.5 MiB: refused at 1 MiB, read at 2 MiB; 64 MiB by default
    const Scratch s("size");
    std::ofstream(s / "padded.json") << text_of(kHcci) << std::string((3u << 19) - text_of(kHcci).size(), ' ');
    const Outcome small = sh(s, "$NMPCGEN check " + s / "padded.json" + " --max-spec-size 1");
    EXPECT_EQ(small.code, 1);
    EXPECT_NE(small.output.find("error: spec file \"" + s / "padded.json" + "\" is larger than the limit of 1 MiB (--max-spec-size raises it)"),
              std::string::npos) << small.output;
    const Outcome large = sh(s, "$NMPCGEN check " + s / "padded.json" + " --max-spec-size 2");
    EXPECT_EQ(large.code, 0) << large.output;
    EXPECT_NE(sh(s, "$NMPCGEN check --help").output.find("--max-spec-size UINT:INT in [1 - 1048576]=64"), std::string::npos);
}

TEST(SpecFile, RunningOutOfMemoryIsAMessageAndExitCode2) {
    // 10 million numbers (20 MB) need about 10 times that as a JSON document: under a 200 MB address-space
    // limit the allocation fails while parsing; the process must not abort (signal 6, exit 134)
    const Scratch s("memory");
    {
        std::ofstream f(s / "huge.json");
        f << "{\"format\": \"nmpcgen-spec\", \"test_vectors\": [";
        for (int i = 0; i < 10000000; ++i) f << (i ? ",0" : "0");
        f << "]}";
    }
    const Outcome r = sh(s, "ulimit -v 200000; $NMPCGEN check " + s / "huge.json" + " --max-spec-size 100");
    EXPECT_EQ(r.code, 2) << r.output.substr(0, 2000);
    EXPECT_EQ(r.output, "nmpcgen: out of memory\n");
}

TEST(Verify, AMissingGeneratedFolderIsNamedAndNothingIsLeftBehind) {
    const Scratch s("verify_missing");
    fs::create_directories(s / "tmp");
    const Outcome r = sh(s, "TMPDIR=" + s / "tmp" + " $NMPCGEN verify " + kHcci + " --generated " + s / "missing");
    EXPECT_EQ(r.code, 2);
    EXPECT_EQ(r.output, "verify: --generated \"" + s / "missing" + "\" is not a folder (it does not exist)\n");
    EXPECT_TRUE(fs::is_empty(s / "tmp"));
}

TEST(Verify, TwoVerifiesAtOnceBothPassAndLeaveNothingBehind) {
    // each works in a folder of its own (mkdtemp), removed on every way out
    const Scratch s("verify_twice");
    fs::create_directories(s / "tmp");
    const Outcome r = sh(s, "export TMPDIR=" + s / "tmp" + "; for i in 1 2; do ($NMPCGEN verify " + kHcci +
                            " --scenarios 1 --cycles 100 | tail -1 > " + s / "v" + "$i) & done; wait; cat " + s / "v1" + " " + s / "v2");
    EXPECT_EQ(r.output, "verify: PASS\nverify: PASS\n");
    EXPECT_TRUE(fs::is_empty(s / "tmp"));
    // and a model-only spec, refused after the folder was made
    json spec = json::parse(text_of(kHcci));
    spec.erase("mpc");
    std::ofstream(s / "model_only.json") << spec.dump();
    const Outcome m = sh(s, "TMPDIR=" + s / "tmp" + " $NMPCGEN verify " + s / "model_only.json");
    EXPECT_EQ(m.code, 1);
    EXPECT_TRUE(fs::is_empty(s / "tmp"));
}
