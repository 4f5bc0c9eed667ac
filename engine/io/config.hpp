// Case files: a TOML table with key tracking, so unknown keys and wrong types are errors that
// name the file, line and key. Modules read their own sections through Section.
#pragma once
#include "core/error.hpp"
#include "core/types.hpp"

#include <toml++/toml.h>

#include <array>
#include <cmath>
#include <filesystem>
#include <limits>
#include <optional>
#include <set>
#include <string>
#include <vector>

namespace sabo {

class Config;

/// The values a case number may take. Every number and integer key states one, so a key cannot
/// be read without its range: `Range::gt(0)` is > 0, `Range::ge(0).le(1)` is [0, 1],
/// `Range::any()` any value. NaN and infinity are never accepted. `hint` says what the key is
/// (units, meaning) in the message of a value outside the range.
struct Range {
    double lo = -std::numeric_limits<double>::infinity();
    double hi = std::numeric_limits<double>::infinity();
    bool lo_open = false, hi_open = false;
    std::string hint;

    static Range any() { return {}; }
    static Range gt(double v) { return Range{}.above(v); }
    static Range ge(double v) { return Range{}.from(v); }
    Range above(double v) const { return bound(true, v, true); }
    Range from(double v) const { return bound(true, v, false); }
    Range lt(double v) const { return bound(false, v, true); }
    Range le(double v) const { return bound(false, v, false); }
    Range because(std::string h) const {
        Range r = *this;
        r.hint = std::move(h);
        return r;
    }

    bool contains(double v) const {
        return std::isfinite(v) && (lo_open ? v > lo : v >= lo) && (hi_open ? v < hi : v <= hi);
    }
    /// "> 0", ">= 0", "<= 1", "in [0, 1)", "finite".
    std::string describe() const;

private:
    /// This range with its lower (or upper) bound set to v, open or closed.
    Range bound(bool lower, double v, bool open) const {
        Range r = *this;
        (lower ? r.lo : r.hi) = v;
        (lower ? r.lo_open : r.hi_open) = open;
        return r;
    }
};

/// A view of one table of the case file at a dotted path. Every key read is marked used.
class Section {
public:
    Section(Config* cfg, const toml::table* t, std::string path)
        : cfg_(cfg), t_(t), path_(std::move(path)) {}

    const std::string& path() const { return path_; }
    bool has(const std::string& key) const { return t_ && t_->contains(key); }
    bool exists() const { return t_ != nullptr; }

    /// A number (an integer is taken too) in `range`; a given value outside it fails naming
    /// the key, the range and the value. A default is not checked.
    double number(const std::string& key, const Range& range, std::optional<double> def = {}) const;
    std::int64_t integer(const std::string& key, const Range& range,
                         std::optional<std::int64_t> def = {}) const;
    bool boolean(const std::string& key, std::optional<bool> def = {}) const;
    std::string string(const std::string& key, std::optional<std::string> def = {}) const;
    /// A string that must be one of `choices`.
    std::string choice(const std::string& key, const std::vector<std::string>& choices,
                       std::optional<std::string> def = {}) const;
    /// An array of 3 finite numbers, each in `range` (any by default).
    Vec3d vec3(const std::string& key, std::optional<Vec3d> def = {},
               const Range& range = Range::any()) const;
    std::array<bool, 3> bool3(const std::string& key, std::array<bool, 3> def) const;
    std::vector<std::string> strings(const std::string& key, std::vector<std::string> def) const;
    /// A file named relative to the case file's folder; one that does not exist fails.
    std::filesystem::path file(const std::string& key) const;
    /// Sub-table; an absent one gives an empty Section. Marks it used.
    Section table(const std::string& key) const;
    /// Array of tables ([[key]]); absent gives none.
    std::vector<Section> tables(const std::string& key) const;

    /// "file:line" of a key (or of this table), for messages.
    std::string where(const std::string& key = {}) const;
    /// Full dotted name of a key in this section.
    std::string full(const std::string& key) const {
        return path_.empty() ? key : path_ + "." + key;
    }
    /// Throws Error "file:line: key 'path.key': msg".
    [[noreturn]] void fail(const std::string& key, const std::string& msg) const;

private:
    const toml::node* node(const std::string& key) const;
    /// Fails naming the key when v is outside range.
    void check(const std::string& key, const Range& range, double v) const;
    /// Looks up key, applies the default, converts or fails naming what was expected.
    template <class T, class Convert>
    T scalar(const std::string& key, const std::optional<T>& def, Convert convert,
             const char* expected) const;
    Config* cfg_;
    const toml::table* t_;
    std::string path_;
};

class Config {
public:
    /// Parses a file; a missing file or a syntax error throws naming the file (and line).
    static Config load(const std::filesystem::path& file);
    static Config parse(const std::string& text, const std::string& name);

    /// Applies "a.b.c=value" (value parsed as TOML, else taken as a string).
    void set(const std::string& assignment);
    Section root() { return Section(this, &table_, ""); }
    /// Throws on the first key no module read.
    void check_unused() const;
    const toml::table& table() const { return table_; }
    const std::string& file() const { return file_; }
    const std::filesystem::path& dir() const { return dir_; }
    void mark(const std::string& path) { used_.insert(path); }

private:
    toml::table table_;
    std::string file_;
    std::filesystem::path dir_;
    std::set<std::string> used_;
};

} // namespace sabo
