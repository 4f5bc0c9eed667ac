// DAG derivation on hand-built node specs, and the StepGraph / staged executors.
#include "error_of.hpp"
#include "graph/program.hpp"
#include "module/module.hpp"

#include <doctest/doctest.h>
#include <tbb/task_arena.h>

#include <atomic>
#include <chrono>
#include <thread>

using namespace sabo;

namespace {
NodeSpec spec(const std::string& name, int stage) {
    NodeSpec s;
    s.name = name;
    s.stage = stage;
    return s;
}
} // namespace

TEST_CASE("derived edges: RAW, WAR, WAW and independence") {
    std::vector<NodeSpec> s;
    s.push_back(spec("a.write_x", 0));
    s.back().writes("field:x");
    s.push_back(spec("b.read_x", 1));
    s.back().reads("field:x").writes("field:y");
    s.push_back(spec("c.rewrite_x", 2));
    s.back().writes("field:x");
    s.push_back(spec("d.read_z", 1)); // stage 1 but touches nothing above: free
    s.back().reads("field:z").writes("field:w");
    Dag d = derive_dag(s, Phase::predictor);
    CHECK(d.reasons("a.write_x", "b.read_x") == std::vector<std::string>{"RAW field:x"});
    CHECK(d.reasons("b.read_x", "c.rewrite_x") == std::vector<std::string>{"WAR field:x"});
    CHECK(d.reasons("a.write_x", "c.rewrite_x") == std::vector<std::string>{"WAW field:x"});
    CHECK_FALSE(d.has_edge("a.write_x", "d.read_z"));
    CHECK_FALSE(d.reaches(d.find("d.read_z"), d.find("c.rewrite_x")));
    CHECK(d.edges.size() == 3);
}

TEST_CASE("accumulators get a sum node, and run independently") {
    std::vector<NodeSpec> s;
    s.push_back(spec("p.forces", 30));
    s.back().reads("field:x").accumulates("field:f");
    s.push_back(spec("q.forces", 30));
    s.back().reads("field:x").accumulates("field:f");
    s.push_back(spec("r.integrate", 50));
    s.back().reads("field:f").writes("field:x");
    Dag d = derive_dag(s, Phase::predictor);
    REQUIRE(d.find("sum.f") >= 0);
    CHECK(d.has_edge("p.forces", "sum.f"));
    CHECK(d.has_edge("q.forces", "sum.f"));
    CHECK(d.reasons("sum.f", "r.integrate") == std::vector<std::string>{"RAW field:f"});
    CHECK_FALSE(d.has_edge("p.forces", "q.forces"));
    CHECK_FALSE(d.has_edge("q.forces", "p.forces"));
    CHECK(d.has_edge("p.forces", "r.integrate")); // WAR on x
    // A single accumulator writes directly: no sum node.
    s.erase(s.begin() + 1);
    Dag d1 = derive_dag(s, Phase::predictor);
    CHECK(d1.find("sum.f") < 0);
    CHECK(d1.reasons("p.forces", "r.integrate") ==
          std::vector<std::string>{"RAW field:f", "WAR field:x"});
}

TEST_CASE("accumulators of a global are chained; reading what one accumulates is an error") {
    std::vector<NodeSpec> s;
    s.push_back(spec("a.wrench", 40));
    s.back().accumulates("global:torque");
    s.push_back(spec("b.wrench", 40));
    s.back().accumulates("global:torque");
    Dag d = derive_dag(s, Phase::predictor);
    CHECK(d.find("sum.torque") < 0); // no buffers for globals: the nodes run one after another
    CHECK(d.reasons("a.wrench", "b.wrench") == std::vector<std::string>{"WAW global:torque"});
    std::vector<NodeSpec> bad;
    bad.push_back(spec("c.self", 30));
    bad.back().reads("field:f").accumulates("field:f");
    try {
        derive_dag(bad, Phase::predictor);
        FAIL("expected an error");
    } catch (const Error& e) {
        CHECK(std::string(e.what()).find("c.self") != std::string::npos);
    }
}

TEST_CASE("a read with no writer is an error naming the node") {
    std::vector<NodeSpec> s;
    s.push_back(spec("m.uses_ghost", 10));
    s.back().reads("field:ghost");
    try {
        check_reads(s, {});
        FAIL("expected an error");
    } catch (const Error& e) {
        CHECK(std::string(e.what()).find("m.uses_ghost") != std::string::npos);
        CHECK(std::string(e.what()).find("field:ghost") != std::string::npos);
    }
    CHECK_NOTHROW(check_reads(s, {"field:ghost"}));
}

TEST_CASE("phases: a node runs only in its phases") {
    std::vector<NodeSpec> s;
    s.push_back(spec("i.predict", 50));
    s.back().phases = phase_bit(Phase::predictor);
    s.push_back(spec("i.correct", 50));
    s.back().phases = phase_bit(Phase::corrector);
    CHECK(derive_dag(s, Phase::predictor).find("i.correct") < 0);
    CHECK(derive_dag(s, Phase::corrector).find("i.correct") >= 0);
}

TEST_CASE("StepGraph: order respected, independent nodes overlap, errors name the node") {
    ParticleStore store;
    std::vector<NodeSpec> s;
    std::atomic<int> seq{0};
    std::atomic<int> order_a{-1}, order_b{-1}, order_c{-1};
    std::atomic<bool> in_x{false}, in_y{false};
    std::atomic<bool> x_saw_y{false}, y_saw_x{false};
    std::atomic<bool> fail{false};
    auto wait_for = [](std::atomic<bool>& flag) {
        const auto t0 = std::chrono::steady_clock::now();
        while (!flag.load()) {
            if (std::chrono::steady_clock::now() - t0 > std::chrono::seconds(5))
                return false;
            std::this_thread::yield();
        }
        return true;
    };
    s.push_back(spec("t.a", 0));
    s.back().writes("global:u");
    s.back().body = [&](NodeContext&) { order_a = seq++; };
    s.push_back(spec("t.x", 1));
    s.back().reads("global:u").writes("global:v1");
    s.back().body = [&](NodeContext&) {
        in_x = true;
        x_saw_y = wait_for(in_y);
    };
    s.push_back(spec("t.y", 1));
    s.back().reads("global:u").writes("global:v2");
    s.back().body = [&](NodeContext&) {
        in_y = true;
        y_saw_x = wait_for(in_x);
        if (fail)
            throw std::runtime_error("boom");
    };
    s.push_back(spec("t.c", 2));
    s.back().reads("global:v1").reads("global:v2");
    s.back().body = [&](NodeContext&) { order_c = seq++; };

    tbb::task_arena arena(2);
    arena.execute([&] {
        PhaseProgram prog(derive_dag(s, Phase::predictor), s, store, nullptr);
        StepGraph g(prog);
        StepInfo info;
        g.run(info);
        CHECK(order_a == 0);
        CHECK(order_c == 1);
        // Both saw the other running: they overlapped (two threads are available).
        CHECK(x_saw_y.load());
        CHECK(y_saw_x.load());

        fail = true;
        in_x = in_y = false;
        seq = 0;
        order_c = -1;
        try {
            g.run(info);
            FAIL("expected the node's error");
        } catch (const Error& e) {
            CHECK(std::string(e.what()).find("t.y") != std::string::npos);
            CHECK(std::string(e.what()).find("boom") != std::string::npos);
        }
        CHECK(order_c == -1); // successors of a failed node are skipped
        fail = false;
        in_x = in_y = false;
        seq = 0;
        CHECK_NOTHROW(g.run(info)); // the graph runs again
        CHECK(order_c == 1);
    });
}

TEST_CASE("accumulation buffers are summed in order; graph and staged agree") {
    ParticleStore store;
    FieldId f = store.declare("f", {.type = FieldType::f64}, "test");
    FieldId out = store.declare("out", {.type = FieldType::f64}, "test");
    for (int i = 0; i < 1000; ++i)
        store.add(Kind::fluid, Vec3d::Zero());
    std::vector<NodeSpec> s;
    for (int k = 0; k < 3; ++k) {
        s.push_back(spec("acc.term" + std::to_string(k), 30));
        s.back().accumulates("field:f");
        s.back().body = [f, k](NodeContext& c) {
            auto b = c.accum<double>(f);
            for (std::size_t i = 0; i < b.size(); ++i)
                b[i] += (k + 1) * 0.1 * double(i);
        };
    }
    s.push_back(spec("acc.use", 50));
    s.back().reads("field:f").writes("field:out");
    s.back().body = [f, out](NodeContext& c) {
        auto src = c.read<double>(f);
        auto dst = c.write<double>(out);
        for (std::size_t i = 0; i < src.size(); ++i)
            dst[i] = src[i];
    };
    std::vector<double> via_graph, via_staged;
    tbb::task_arena(2).execute([&] {
        PhaseProgram prog(derive_dag(s, Phase::predictor), s, store, nullptr);
        StepInfo info;
        StepGraph(prog).run(info);
        auto o = store.get<double>(out);
        via_graph.assign(o.begin(), o.end());
        StagedExecutor(prog).run(info);
        via_staged.assign(o.begin(), o.end());
    });
    CHECK(via_graph == via_staged);
    for (int i : {0, 1, 999})
        CHECK(via_graph[i] == ((0.1 * i + 0.2 * i) + 0.30000000000000004 * i));
}

TEST_CASE(
    "Declarations: a node's reference outlives later nodes; a name declared twice is an error") {
    ParticleStore store;
    Declarations d(store);
    d.set_module("m");
    NodeSpec& first = d.node("a", stage::kForces);
    for (int k = 0; k < 100; ++k) // enough to move a vector's storage several times
        d.node(std::to_string(k), stage::kForces);
    first.reads("field:rho"); // still the node "m.a" (a vector's reference would dangle here)
    CHECK(d.nodes().front().name == "m.a");
    CHECK(d.nodes().front().access.size() == 1);
    CHECK(test::error_of([&] { d.node("a", stage::kPost); }) ==
          "module 'm' declares the node 'm.a' twice");
}

TEST_CASE("the checked build holds a node to its declarations; other builds do not check") {
    ParticleStore store;
    FieldId f = store.declare("f", {.type = FieldType::f64}, "test");
    store.declare("g", {.type = FieldType::f64}, "test");
    store.add(Kind::fluid, Vec3d::Zero());
    double value = 0;
    const Shared<double> handle(global_res("x"), value);
    const Shared<double> other(global_res("y"), value);
    auto run = [&](std::function<void(NodeContext&)> body) {
        std::vector<NodeSpec> s{spec("t.node", 30)};
        s.back().reads("field:f").reads("field:g").writes("global:x");
        s.back().body = std::move(body);
        PhaseProgram prog(derive_dag(s, Phase::predictor), s, store, nullptr);
        StepInfo info;
        return test::error_of([&] {
            const checked::StepScope running;
            StagedExecutor(prog).run(info);
        });
    };
    // Declared: no error in any build.
    CHECK(run([&](NodeContext& c) { c.write(handle) = c.read<double>(f)[0]; }).empty());
    const std::string write_field = run([&](NodeContext& c) { c.write<double>(f); });
    const std::string read_global = run([&](NodeContext& c) { (void)c.read(other); });
    const std::string around = run([&](NodeContext&) { (void)store.get<double>(f); });
    const std::string handle_around = run([&](NodeContext&) { *handle = 1; });
    if (checked::kEnabled) {
        CHECK(write_field == "node 't.node' writes field 'f' without declaring it");
        CHECK(read_global == "node 't.node' reads 'global:y' without declaring it");
        CHECK(around.rfind("node 't.node': field 'f' accessed directly during a step", 0) == 0);
        CHECK(handle_around.rfind("node 't.node': 'global:x' accessed directly during a step", 0) ==
              0);
    } else {
        CHECK(write_field.empty());
        CHECK(read_global.empty());
        CHECK(around.empty());
        CHECK(handle_around.empty());
    }
    // Outside a step the store and the handles are open (set-up, sample, report).
    CHECK(test::error_of([&] {
              (void)store.get<double>(f);
              *handle = 2;
          }).empty());
}
