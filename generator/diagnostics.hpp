// Error collection for the whole pipeline: every problem is recorded with the JSON path it concerns,
// so a user sees all of them at once ("network.layers[3].weights: expected 16x20, got 16x19").
#pragma once

#include <string>
#include <vector>

namespace nmpcgen {

struct Diagnostic {
    std::string path;     // JSON path, e.g. "network.layers[2].bias"; empty for file-level problems
    std::string message;  // what is wrong, in words
    std::string text() const { return path.empty() ? message : path + ": " + message; }
};

class Diagnostics {
public:
    void error(std::string path, std::string message) {
        items_.push_back({std::move(path), std::move(message)});
    }
    bool ok() const { return items_.empty(); }
    const std::vector<Diagnostic>& items() const { return items_; }
    // All messages, one per line.
    std::string text() const {
        std::string s;
        for (const auto& d : items_) s += d.text() + "\n";
        return s;
    }

private:
    std::vector<Diagnostic> items_;
};

}  // namespace nmpcgen
