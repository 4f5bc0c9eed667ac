// Profiler implementation.
#include "profile/profiler.hpp"

#include "io/output.hpp"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cstdio>
#include <fstream>
#include <sstream>

namespace sabo {

int Profiler::slot(const std::string& name) {
    for (std::size_t i = 0; i < stats_.size(); ++i)
        if (stats_[i].name == name)
            return static_cast<int>(i);
    stats_.push_back({name, 0, 0});
    return static_cast<int>(stats_.size() - 1);
}

void Profiler::record(int s, std::int64_t t0, std::int64_t t1, int thread) {
    Stat& st = stats_[s];
    ++st.calls;
    st.total_ns += t1 - t0;
    if (trace_)
        events_.local().push_back({s, thread, t0, t1});
}

void Profiler::record_engine(const std::string& name, std::int64_t t0, std::int64_t t1) {
    record(slot(name), t0, t1, 0);
}

void Profiler::reset() {
    for (auto& s : stats_)
        s.calls = s.total_ns = 0;
    for (auto& v : events_)
        v.clear();
    origin_ = now_ns();
}

toml::table Profiler::summary(std::int64_t step_ns) const {
    toml::table t;
    for (const auto& s : stats_) {
        if (s.calls == 0)
            continue;
        toml::table e;
        e.insert("calls", s.calls);
        e.insert("total_ms", s.total_ns * 1e-6);
        e.insert("mean_ms", s.total_ns * 1e-6 / double(s.calls));
        e.insert("share", step_ns > 0 ? double(s.total_ns) / double(step_ns) : 0.0);
        t.insert(s.name, std::move(e));
    }
    return t;
}

std::string Profiler::table(std::int64_t step_ns) const {
    std::vector<const Stat*> v;
    for (const auto& s : stats_)
        if (s.calls)
            v.push_back(&s);
    std::sort(v.begin(), v.end(), [](auto* a, auto* b) { return a->total_ns > b->total_ns; });
    std::ostringstream o;
    char line[160];
    std::snprintf(line, sizeof line, "%-28s %10s %12s %10s %7s\n", "node", "calls", "total ms",
                  "mean ms", "share");
    o << line;
    for (auto* s : v) {
        std::snprintf(line, sizeof line, "%-28s %10lld %12.1f %10.3f %6.1f%%\n", s->name.c_str(),
                      static_cast<long long>(s->calls), s->total_ns * 1e-6,
                      s->total_ns * 1e-6 / double(s->calls),
                      step_ns > 0 ? 100.0 * double(s->total_ns) / double(step_ns) : 0.0);
        o << line;
    }
    o << "(shares are of the stepping loop's wall time; overlapping nodes can sum past 100%)\n";
    return o.str();
}

void Profiler::write_trace(const std::filesystem::path& path) const {
    // Chrome's trace event format: complete events ("X") in microseconds, one per node run.
    // Each event is formatted by the JSON library (names escaped) and streamed, so a long run's
    // trace costs its text and not a document tree of millions of objects.
    std::ostringstream o;
    o << R"({"displayTimeUnit":"ms","traceEvents":[)" << "\n";
    bool first = true;
    for (const auto& v : events_)
        for (const auto& e : v) {
            const nlohmann::json ev = {{"name", stats_[e.slot].name},
                                       {"cat", "node"},
                                       {"ph", "X"},
                                       {"ts", (e.t0 - origin_) * 1e-3},
                                       {"dur", (e.t1 - e.t0) * 1e-3},
                                       {"pid", 1},
                                       {"tid", e.thread}};
            o << (first ? "" : ",\n") << ev.dump();
            first = false;
        }
    o << "\n]}\n";
    write_file_atomic(path, o.str());
}

} // namespace sabo
