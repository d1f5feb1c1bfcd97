// The per-cycle CSV log stays bounded: one rotation, never more than 2 * max_bytes on disk.
#include <gtest/gtest.h>

#include <sys/stat.h>

#include <cerrno>
#include <cstdio>
#include <fstream>
#include <sstream>
#include <string>

#include "rt_log.h"

namespace {
std::string slurp(const std::string& p) {
    std::ifstream f(p);
    std::stringstream s;
    s << f.rdbuf();
    return s.str();
}
long long file_size(const std::string& p) {
    struct stat st;
    return stat(p.c_str(), &st) == 0 ? static_cast<long long>(st.st_size) : -1;
}
}  // namespace

TEST(Log, RotatesAndStaysBounded) {
    const std::string path = std::string(RT_TEST_TMP) + "/cycles.csv";
    std::remove((path + ".1").c_str());
    std::remove(path.c_str());
    rt_log l;
    ASSERT_EQ(rt_log_open(&l, path.c_str(), 4096, "a,b,c"), 0);
    const std::string line = "0.123456,1,,305419896,12345,12345,1,0,2,3,45,812.3,990.1,0.9,0.3,210.5";
    for (int i = 0; i < 5000; ++i) {
        ASSERT_EQ(rt_log_line(&l, line.c_str()), 0);
        if (i % 500 == 0) {
            EXPECT_LE(file_size(path), 4096);
        }
    }
    rt_log_close(&l);
    EXPECT_LE(file_size(path), 4096);
    EXPECT_GT(file_size(path + ".1"), 4096 - 200);
    EXPECT_LE(file_size(path + ".1"), 4096);
    // every file starts with the header
    FILE* f = std::fopen((path + ".1").c_str(), "r");
    ASSERT_NE(f, nullptr);
    char buf[16] = {0};
    ASSERT_NE(std::fgets(buf, sizeof buf, f), nullptr);
    std::fclose(f);
    EXPECT_STREQ(buf, "a,b,c\n");
}

// A restart continues the log (same header) instead of truncating it; every line reaches the file at once.
TEST(Log, AppendsAcrossRestartsAndFlushesEveryLine) {
    const std::string path = std::string(RT_TEST_TMP) + "/append.csv";
    std::remove(path.c_str());
    std::remove((path + ".1").c_str());
    rt_log l;
    ASSERT_EQ(rt_log_open(&l, path.c_str(), 1 << 20, "h1,h2"), 0);
    ASSERT_EQ(rt_log_line(&l, "1,2"), 0);
    EXPECT_EQ(slurp(path), "h1,h2\n1,2\n");  // on disk before close (a kill -9 here loses nothing)
    rt_log_close(&l);
    ASSERT_EQ(rt_log_open(&l, path.c_str(), 1 << 20, "h1,h2"), 0);
    ASSERT_EQ(rt_log_line(&l, "3,4"), 0);
    rt_log_close(&l);
    EXPECT_EQ(slurp(path), "h1,h2\n1,2\n3,4\n");
    // another header (another runtime version or spec): the old file is kept as .1
    ASSERT_EQ(rt_log_open(&l, path.c_str(), 1 << 20, "h1,h2,h3"), 0);
    rt_log_close(&l);
    EXPECT_EQ(slurp(path), "h1,h2,h3\n");
    EXPECT_EQ(slurp(path + ".1"), "h1,h2\n1,2\n3,4\n");
}

// A failed write is reported once with its errno; nothing is written after it.
TEST(Log, WriteErrorsAreReported) {
    rt_log l;
    EXPECT_EQ(rt_log_open(&l, "/dev/full", 1 << 20, "h"), -1);  // the header does not fit
    const std::string path = std::string(RT_TEST_TMP) + "/full.csv";
    std::remove(path.c_str());
    ASSERT_EQ(rt_log_open(&l, path.c_str(), 1 << 20, "h"), 0);
    std::fclose(l.f);
    l.f = std::fopen("/dev/full", "w");  // the disk fills up
    ASSERT_NE(l.f, nullptr);
    EXPECT_EQ(rt_log_line(&l, "1"), -1);
    EXPECT_EQ(l.failed, ENOSPC);
    EXPECT_STREQ(l.what, "flush");
    EXPECT_EQ(rt_log_line(&l, "2"), 1);
    rt_log_close(&l);
}
