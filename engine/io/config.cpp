// Case file reading with used-key tracking and messages that name file, line and key.
#include "io/config.hpp"

#include <cstdio>
#include <fstream>
#include <sstream>

namespace sabo {

namespace {
std::string type_name(const toml::node& n) {
    switch (n.type()) {
    case toml::node_type::table:
        return "a table";
    case toml::node_type::array:
        return "an array";
    case toml::node_type::string:
        return "a string";
    case toml::node_type::integer:
        return "an integer";
    case toml::node_type::floating_point:
        return "a number";
    case toml::node_type::boolean:
        return "a boolean";
    default:
        return "a date/time";
    }
}
std::string format(double v) {
    char buf[32];
    std::snprintf(buf, sizeof buf, "%.6g", v);
    return buf;
}
std::optional<double> as_number(const toml::node& n) {
    if (auto v = n.as_floating_point())
        return v->get();
    if (auto v = n.as_integer())
        return static_cast<double>(v->get());
    return std::nullopt;
}
/// "> 0 (m), got -1": what a value outside range is told.
std::string out_of_range(const Range& range, double v) {
    std::string msg = std::isfinite(v) ? range.describe() : "finite";
    if (!range.hint.empty())
        msg += " (" + range.hint + ")";
    return msg + ", got " + format(v);
}
} // namespace

Config Config::parse(const std::string& text, const std::string& name) {
    Config c;
    c.file_ = name;
    c.dir_ = std::filesystem::path(name).parent_path();
    try {
        c.table_ = toml::parse(text, name);
    } catch (const toml::parse_error& e) {
        const auto& s = e.source();
        throw Error(name + ":" + std::to_string(s.begin.line) + ":" +
                    std::to_string(s.begin.column) + ": " + std::string(e.description()));
    }
    return c;
}

Config Config::load(const std::filesystem::path& file) {
    std::ifstream in(file);
    if (!in)
        throw Error(file.string() + ": cannot open case file");
    std::ostringstream ss;
    ss << in.rdbuf();
    return parse(ss.str(), file.string());
}

void Config::set(const std::string& assignment) {
    const auto eq = assignment.find('=');
    if (eq == std::string::npos || eq == 0)
        throw Error("--set '" + assignment + "': expected key.path=value");
    const std::string path = assignment.substr(0, eq);
    const std::string value = assignment.substr(eq + 1);
    toml::table parsed;
    try {
        parsed = toml::parse("v = " + value);
    } catch (const toml::parse_error&) {
        parsed = toml::table{{"v", value}}; // bare words are strings: --set fluid.rheology=hbp
    }
    // The key's path by toml++ (toml::path: keys separated by dots, name[i] for table i of an
    // array of tables, [[name]]); the tables on the way are made where they are missing.
    const toml::path keys(path);
    bool ok = !keys.empty() && keys[keys.size() - 1].type() == toml::path_component_type::key;
    for (std::size_t c = 0; ok && c < keys.size(); ++c)
        ok = keys[c].type() != toml::path_component_type::key || !keys[c].key().empty();
    if (!ok)
        throw Error("--set '" + assignment +
                    "': expected key.path=value (keys separated by dots, name[i] for the i-th "
                    "[[name]] table)");
    toml::node* node = &table_;
    const std::size_t n = keys.size();
    for (std::size_t c = 0; c + 1 < n; ++c) {
        const toml::path_component& pc = keys[c];
        const std::string where = keys.subpath(0, c + 1).str();
        const bool indexed = keys[c + 1].type() == toml::path_component_type::array_index;
        if (pc.type() == toml::path_component_type::key) {
            toml::table* t = node->as_table(); // checked below when the node was reached
            toml::node* child = t->get(pc.key());
            if (!child && indexed)
                throw Error("--set '" + assignment + "': '" + where +
                            "' is not an array of tables of the case");
            if (!child) {
                t->insert(pc.key(), toml::table{});
                child = t->get(pc.key());
            }
            node = child;
        } else {
            toml::array* arr = node->as_array();
            if (!arr || pc.index() >= arr->size() || !arr->get(pc.index())->is_table())
                throw Error("--set '" + assignment + "': '" + where +
                            "' is not a table of the case");
            node = arr->get(pc.index());
        }
        // What a key follows must be a table (an index follows an array, checked above).
        if (!indexed && !node->is_table())
            throw Error("--set '" + assignment + "': '" + where + "' is not a table");
    }
    node->as_table()->insert_or_assign(keys[n - 1].key(), *parsed.get("v"));
}

static void walk_unused(const toml::table& t, const std::string& prefix,
                        const std::set<std::string>& used, const std::string& file) {
    for (const auto& [k, v] : t) {
        const std::string path =
            prefix.empty() ? std::string(k.str()) : prefix + "." + std::string(k.str());
        if (auto sub = v.as_table()) {
            if (!used.count(path))
                throw Error(file + ":" + std::to_string(v.source().begin.line) +
                            ": unknown section '" + path + "'");
            walk_unused(*sub, path, used, file);
        } else if (auto arr = v.as_array(); arr && arr->is_array_of_tables() && !arr->empty()) {
            if (!used.count(path))
                throw Error(file + ":" + std::to_string(v.source().begin.line) + ": unknown key '" +
                            path + "'");
            for (std::size_t i = 0; i < arr->size(); ++i)
                walk_unused(*arr->get(i)->as_table(), path + "[" + std::to_string(i) + "]", used,
                            file);
        } else if (!used.count(path)) {
            const auto line = v.source().begin.line;
            throw Error(file + (line ? ":" + std::to_string(line) : std::string(" (--set)")) +
                        ": unknown key '" + path + "'");
        }
    }
}

void Config::check_unused() const {
    walk_unused(table_, "", used_, file_);
}

const toml::node* Section::node(const std::string& key) const {
    if (!t_)
        return nullptr;
    const toml::node* n = t_->get(key);
    if (n)
        cfg_->mark(full(key));
    return n;
}

std::string Section::where(const std::string& key) const {
    const toml::node* n =
        key.empty() ? static_cast<const toml::node*>(t_) : (t_ ? t_->get(key) : nullptr);
    if (!n || !n->source().begin.line)
        n = t_; // a missing key: the line of its table
    std::string w = cfg_->file();
    if (n && n->source().begin.line) {
        w += ':'; // two appends: GCC 12 warns falsely (-Wrestrict) on ":" + std::to_string()
        w += std::to_string(n->source().begin.line);
    }
    return w;
}

void Section::fail(const std::string& key, const std::string& msg) const {
    throw Error(where(key) + ": key '" + full(key) + "' " + msg);
}

template <class T, class Convert>
T Section::scalar(const std::string& key, const std::optional<T>& def, Convert convert,
                  const char* expected) const {
    const toml::node* n = node(key);
    if (!n) {
        if (def)
            return *def;
        fail(key, "is required");
    }
    if (std::optional<T> v = convert(*n))
        return *v;
    fail(key, std::string("must be ") + expected + ", got " + type_name(*n));
}

std::string Range::describe() const {
    const bool has_lo = std::isfinite(lo), has_hi = std::isfinite(hi);
    if (has_lo && has_hi)
        return std::string("in ") + (lo_open ? "(" : "[") + format(lo) + ", " + format(hi) +
               (hi_open ? ")" : "]");
    if (has_lo)
        return (lo_open ? "> " : ">= ") + format(lo);
    if (has_hi)
        return (hi_open ? "< " : "<= ") + format(hi);
    return "finite";
}

void Section::check(const std::string& key, const Range& range, double v) const {
    if (!range.contains(v))
        fail(key, "must be " + out_of_range(range, v));
}

double Section::number(const std::string& key, const Range& range,
                       std::optional<double> def) const {
    const double v = scalar<double>(key, def, as_number, "a number");
    if (has(key))
        check(key, range, v);
    return v;
}

std::int64_t Section::integer(const std::string& key, const Range& range,
                              std::optional<std::int64_t> def) const {
    const std::int64_t v = scalar<std::int64_t>(
        key, def, [](const toml::node& n) { return n.value_exact<std::int64_t>(); }, "an integer");
    if (has(key))
        check(key, range, static_cast<double>(v));
    return v;
}

bool Section::boolean(const std::string& key, std::optional<bool> def) const {
    return scalar<bool>(
        key, def, [](const toml::node& n) { return n.value_exact<bool>(); }, "true or false");
}

std::string Section::string(const std::string& key, std::optional<std::string> def) const {
    return scalar<std::string>(
        key, def, [](const toml::node& n) { return n.value_exact<std::string>(); }, "a string");
}

std::string Section::choice(const std::string& key, const std::vector<std::string>& choices,
                            std::optional<std::string> def) const {
    const std::string v = string(key, def);
    for (const auto& c : choices)
        if (c == v)
            return v;
    std::string list;
    for (const auto& c : choices)
        list += (list.empty() ? "" : ", ") + c;
    fail(key, "is '" + v + "', expected one of: " + list);
}

Vec3d Section::vec3(const std::string& key, std::optional<Vec3d> def, const Range& range) const {
    const toml::node* n = node(key);
    if (!n) {
        if (def)
            return *def;
        fail(key, "is required");
    }
    const toml::array* a = n->as_array();
    if (!a || a->size() != 3)
        fail(key, "must be an array of 3 numbers, got " + type_name(*n));
    Vec3d v;
    for (int i = 0; i < 3; ++i) {
        auto x = as_number(*a->get(i));
        if (!x)
            fail(key, "must be an array of 3 numbers");
        if (!range.contains(*x))
            fail(key, "must have every component " + out_of_range(range, *x));
        v[i] = *x;
    }
    return v;
}

std::array<bool, 3> Section::bool3(const std::string& key, std::array<bool, 3> def) const {
    const toml::node* n = node(key);
    if (!n)
        return def;
    const toml::array* a = n->as_array();
    if (!a || a->size() != 3)
        fail(key, "must be an array of 3 booleans");
    std::array<bool, 3> v{};
    for (int i = 0; i < 3; ++i) {
        auto b = a->get(i)->as_boolean();
        if (!b)
            fail(key, "must be an array of 3 booleans");
        v[i] = b->get();
    }
    return v;
}

std::vector<std::string> Section::strings(const std::string& key,
                                          std::vector<std::string> def) const {
    const toml::node* n = node(key);
    if (!n)
        return def;
    const toml::array* a = n->as_array();
    if (!a)
        fail(key, "must be an array of strings, got " + type_name(*n));
    std::vector<std::string> out;
    for (const auto& e : *a) {
        auto s = e.as_string();
        if (!s)
            fail(key, "must be an array of strings");
        out.push_back(s->get());
    }
    return out;
}

std::filesystem::path Section::file(const std::string& key) const {
    const auto path = cfg_->dir() / string(key);
    if (!std::filesystem::exists(path)) {
        std::string msg = path.string(); // (built in steps: GCC 12's -Wrestrict misfires)
        msg += " does not exist";
        fail(key, msg);
    }
    return path;
}

Section Section::table(const std::string& key) const {
    const toml::node* n = node(key);
    if (!n)
        return Section(cfg_, nullptr, full(key));
    if (!n->is_table())
        fail(key, "must be a table, got " + type_name(*n));
    return Section(cfg_, n->as_table(), full(key));
}

std::vector<Section> Section::tables(const std::string& key) const {
    const toml::node* n = node(key);
    std::vector<Section> out;
    if (!n)
        return out;
    const toml::array* a = n->as_array();
    if (!a || !a->is_array_of_tables())
        fail(key, "must be an array of tables ([[" + full(key) + "]])");
    for (std::size_t i = 0; i < a->size(); ++i) {
        const std::string p = full(key) + "[" + std::to_string(i) + "]";
        out.emplace_back(cfg_, a->get(i)->as_table(), p);
    }
    return out;
}

} // namespace sabo
