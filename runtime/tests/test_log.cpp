// The per-cycle CSV log stays bounded: one rotation, never more than 2 * max_bytes on disk.
#include <gtest/gtest.h>

#include <sys/stat.h>

#include <cstdio>
#include <string>

#include "rt_log.h"

namespace {
long long file_size(const std::string& p) {
    struct stat st;
    return stat(p.c_str(), &st) == 0 ? static_cast<long long>(st.st_size) : -1;
}
}  // namespace

TEST(Log, RotatesAndStaysBounded) {
    const std::string path = std::string(RT_TEST_TMP) + "/cycles.csv";
    std::remove((path + ".1").c_str());
    rt_log l;
    ASSERT_EQ(rt_log_open(&l, path.c_str(), 4096, "a,b,c"), 0);
    const std::string line = "0.123456,1,,305419896,12345,12345,1,0,2,3,45,812.3,990.1,0.9,0.3,210.5";
    for (int i = 0; i < 5000; ++i) {
        rt_log_line(&l, line.c_str());
        if (i % 500 == 0) {
            std::fflush(l.f);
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
