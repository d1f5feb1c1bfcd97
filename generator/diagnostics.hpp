// Error collection for the whole pipeline: every problem is recorded with the JSON path it concerns,
// so a user sees all of them at once ("network.layers[3].weights: expected 16x20, got 16x19").
#pragma once

#include <cstddef>
#include <string>
#include <vector>

namespace nmpcgen {

struct Diagnostic {
    std::string path;     // JSON path, e.g. "network.layers[2].bias"; empty for file-level problems
    std::string message;  // what is wrong, in words
    std::string text() const { return path.empty() ? message : path + ": " + message; }
};

// Keeps the first kMaxKept problems and counts all of them: a hostile file can hold millions of bad
// values, and their messages would take more memory and output than the file.
class Diagnostics {
public:
    static constexpr size_t kMaxKept = 100;
    void error(std::string path, std::string message) {
        ++count_;
        if (items_.size() < kMaxKept) items_.push_back({std::move(path), std::move(message)});
    }
    // A warning does not stop generation: a hint that something in a valid spec is probably wrong.
    void warning(std::string path, std::string message) {
        if (warnings_.size() < kMaxKept) warnings_.push_back({std::move(path), std::move(message)});
    }
    const std::vector<Diagnostic>& warnings() const { return warnings_; }
    bool ok() const { return count_ == 0; }
    // Every problem recorded, including those not kept.
    size_t count() const { return count_; }
    const std::vector<Diagnostic>& items() const { return items_; }
    // The kept messages, one per line, and how many more there were.
    std::string text() const {
        std::string s;
        for (const auto& d : items_) s += d.text() + "\n";
        if (count_ > items_.size()) s += "(and " + std::to_string(count_ - items_.size()) + " more)\n";
        return s;
    }

private:
    std::vector<Diagnostic> items_;
    std::vector<Diagnostic> warnings_;
    size_t count_ = 0;
};

}  // namespace nmpcgen
