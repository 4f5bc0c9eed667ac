// Case-file errors name the key and line; --set overrides; plugins load with an ABI check.
#include "error_of.hpp"
#include "module/registry.hpp"

#include <doctest/doctest.h>

using namespace sabo;
using test::error_of;

TEST_CASE("config: unknown keys, wrong types and --set") {
    const std::string text = "[sph]\ndp = 0.02\ncoefh = \"big\"\n[fluid]\nrho0 = 1000\nrhoo = 3\n";
    Config c = Config::parse(text, "case.toml");
    Section root = c.root();
    CHECK(root.table("sph").number("dp", Range::gt(0)) == 0.02);
    const auto wrong = error_of([&] { root.table("sph").number("coefh", Range::any()); });
    CHECK(wrong.find("case.toml:3") != std::string::npos);
    CHECK(wrong.find("sph.coefh") != std::string::npos);
    CHECK(root.table("fluid").number("rho0", Range::any()) == 1000.0); // integers are numbers
    const auto unknown = error_of([&] { c.check_unused(); });
    CHECK(unknown.find("case.toml:6") != std::string::npos);
    CHECK(unknown.find("fluid.rhoo") != std::string::npos);

    Config d = Config::parse("[sph]\ndp = 0.02\n", "x.toml");
    d.set("sph.dp=0.01");
    d.set("bonds.mode=literal");
    d.set("domain.min=[0, 0, 0]");
    CHECK(d.root().table("sph").number("dp", Range::any()) == 0.01);
    CHECK(d.root().table("bonds").string("mode") == "literal");
    CHECK(d.root().table("domain").vec3("min") == Vec3d::Zero());
    CHECK(error_of([&] { d.set("novalue"); }).find("key.path=value") != std::string::npos);
    Config e =
        Config::parse("[[fluid.box]]\nmin = [0, 0, 0]\n[[fluid.box]]\nmin = [1, 1, 1]\n", "y.toml");
    e.set("fluid.box[1].min=[2, 2, 2]");
    CHECK(e.root().table("fluid").tables("box")[1].vec3("min") == Vec3d(2, 2, 2));
    CHECK(error_of([&] { e.set("fluid.box[5].min=[0, 0, 0]"); }).find("fluid.box[5]") !=
          std::string::npos);
    // The path is toml++'s (toml::path): a number on the way is not a table, an index needs an
    // array of tables, empty keys and a path that ends in an index are not key paths.
    CHECK(error_of([&] { e.set("fluid.box[0].min.x=1"); }).find("'fluid.box[0].min' is not a table") !=
          std::string::npos);
    CHECK(error_of([&] { e.set("structure[0].E=1e9"); }).find("'structure' is not an array") !=
          std::string::npos);
    CHECK(error_of([&] { e.set("fluid..x=1"); }).find("key.path=value") != std::string::npos);
    CHECK(error_of([&] { e.set("fluid.box[0]=1"); }).find("key.path=value") != std::string::npos);
    e.set("new.table.key=2"); // tables on the way are made
    CHECK(e.root().table("new").table("table").number("key", Range::any()) == 2);
    CHECK(error_of([] { Config::load("/nonexistent/case.toml"); }).find("/nonexistent/case.toml") !=
          std::string::npos);
    CHECK(error_of([] { Config::parse("[sph\n", "bad.toml"); }).find("bad.toml:1") !=
          std::string::npos);
}

TEST_CASE("config: every number is finite and in its range; the message names it") {
    const std::string text = "[a]\nx = 1.5\nn = 0\nbig = inf\nnan = nan\nv = [0, -1, 2]\n"
                             "w = [1, inf, 0]\nk = 3\n";
    Config c = Config::parse(text, "r.toml");
    Section a = c.root().table("a");
    const auto above = error_of([&] { a.number("x", Range::ge(0).le(1).because("a share")); });
    CHECK(above == "r.toml:2: key 'a.x' must be in [0, 1] (a share), got 1.5");
    CHECK(error_of([&] { a.number("n", Range::gt(0)); }) ==
          "r.toml:3: key 'a.n' must be > 0, got 0");
    CHECK(a.number("n", Range::ge(0)) == 0.0);
    // Infinity and NaN are refused even where any value is allowed.
    CHECK(error_of([&] { a.number("big", Range::any()); }) ==
          "r.toml:4: key 'a.big' must be finite, got inf");
    CHECK(error_of([&] { a.number("nan", Range::gt(0)); }).find("must be finite") !=
          std::string::npos);
    CHECK(error_of([&] { a.vec3("v", {}, Range::ge(0)); }) ==
          "r.toml:6: key 'a.v' must have every component >= 0, got -1");
    CHECK(error_of([&] { a.vec3("w"); }).find("must have every component finite") !=
          std::string::npos);
    CHECK(error_of([&] { a.integer("k", Range::ge(1).lt(3)); }) ==
          "r.toml:8: key 'a.k' must be in [1, 3), got 3");
    CHECK(a.integer("k", Range::ge(1).le(3)) == 3);
    // A default is the module's own value and is not checked; a missing required key is named.
    CHECK(a.number("absent", Range::gt(0), -1.0) == -1.0);
    CHECK(error_of([&] { a.number("absent", Range::gt(0)); }) ==
          "r.toml:1: key 'a.absent' is required");
    CHECK(Range::gt(0).lt(1).describe() == "in (0, 1)");
    CHECK(Range::any().describe() == "finite");
    CHECK(Range::any().le(2).describe() == "<= 2");
}

TEST_CASE("plugins: an example module loads; a wrong ABI is refused") {
    Registry r;
    register_builtin_modules(r);
    CHECK(r.has("sph"));
    CHECK_FALSE(r.has("example"));
    r.load_plugin(SABO_TEST_PLUGIN);
    REQUIRE(r.has("example"));
    CHECK(r.create("example")->name() == "example");
    CHECK(r.origin("example").find("plugin") != std::string::npos);

    Registry r2;
    const auto msg = error_of([&] { r2.load_plugin(SABO_TEST_BAD_PLUGIN); });
    CHECK(msg.find("ABI") != std::string::npos);
    CHECK_FALSE(r2.has("example"));
    CHECK(error_of([&] { r2.load_plugin("/nonexistent.so"); }).find("/nonexistent.so") !=
          std::string::npos);
}
