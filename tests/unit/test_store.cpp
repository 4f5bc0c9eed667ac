// Particle store: the re-sort's permutation of every field type, and on-demand fields.
#include "data/particle_store.hpp"

#include <doctest/doctest.h>

#include <algorithm>
#include <numeric>
#include <random>

using namespace sabo;

TEST_CASE("permute moves every field type whole and drops the particles past keep") {
    ParticleStore st;
    const FieldId f32 = st.declare("a", {.type = FieldType::f32}, "test");
    const FieldId f64 = st.declare("b", {.type = FieldType::f64}, "test");
    const FieldId i32 = st.declare("c", {.type = FieldType::i32}, "test");
    const FieldId v3f = st.declare("d", {.type = FieldType::vec3f}, "test");
    const FieldId v3d = st.declare("e", {.type = FieldType::vec3d}, "test");
    const FieldId tmp = st.declare("s", {.type = FieldType::f32, .sortable = false}, "test");
    constexpr std::size_t n = 10007; // past one 4096-row chunk of the parallel copy
    std::mt19937_64 rng(7);
    std::uniform_real_distribution<double> u(-1e3, 1e3);
    for (std::size_t i = 0; i < n; ++i) {
        const Index p =
            st.add(i % 3 == 0 ? Kind::fluid : Kind::boundary, Vec3d(u(rng), u(rng), u(rng)));
        st.get<float>(f32)[p] = float(u(rng));
        st.get<double>(f64)[p] = u(rng);
        st.get<std::int32_t>(i32)[p] = std::int32_t(rng());
        st.get<Vec3f>(v3f)[p] = Vec3f(float(u(rng)), float(u(rng)), float(u(rng)));
        st.get<Vec3d>(v3d)[p] = Vec3d(u(rng), u(rng), u(rng));
    }
    // A copy of the old values, then a random order that keeps all but 100.
    auto copy = [&](FieldId f, auto tag) {
        using T = decltype(tag);
        auto s = st.get<T>(f);
        return std::vector<T>(s.begin(), s.end());
    };
    const auto a0 = copy(f32, float{});
    const auto b0 = copy(f64, double{});
    const auto c0 = copy(i32, std::int32_t{});
    const auto d0 = copy(v3f, Vec3f{});
    const auto e0 = copy(v3d, Vec3d{});
    const auto id0 = copy(st.id_field(), ParticleId{});
    const auto k0 = copy(st.kind_field(), std::uint8_t{});
    const auto x0 = copy(st.position_field(), Vec3d{});
    std::vector<Index> order(n);
    std::iota(order.begin(), order.end(), Index(0));
    std::shuffle(order.begin(), order.end(), rng);
    const std::size_t keep = n - 100;
    st.permute(order, keep);
    REQUIRE(st.size() == keep);
    CHECK(st.get<float>(tmp).size() == keep);
    bool same = true; // bit for bit: a value moved whole, never mixed with another row's words
    for (std::size_t i = 0; i < keep; ++i) {
        const Index o = order[i];
        same &= st.get<float>(f32)[i] == a0[o] && st.get<double>(f64)[i] == b0[o] &&
                st.get<std::int32_t>(i32)[i] == c0[o] && st.get<Vec3f>(v3f)[i] == d0[o] &&
                st.get<Vec3d>(v3d)[i] == e0[o] && st.get<ParticleId>(st.id_field())[i] == id0[o] &&
                st.kinds()[i] == k0[o] && st.positions()[i] == x0[o];
    }
    CHECK(same);
}

TEST_CASE("an on-demand field is stored only when another module declares it") {
    SUBCASE("no consumer: not stored, holds nothing, typed access names it") {
        ParticleStore st;
        const FieldId f =
            st.declare("normal", {.type = FieldType::vec3f, .on_demand = true}, "provider");
        const std::size_t before = st.bytes();
        st.drop_unconsumed();
        st.add(Kind::boundary, Vec3d::Zero());
        st.add(Kind::boundary, Vec3d::Ones());
        CHECK_FALSE(st.field(f).stored());
        CHECK(st.field(f).size() == 0);
        CHECK(st.bytes() == before + 2 * (sizeof(ParticleId) + 1 + sizeof(Vec3d)));
        CHECK_THROWS_WITH(st.get<Vec3f>(f),
                          doctest::Contains("'normal' is not stored: it is declared on demand"));
        std::vector<Index> order{1, 0};
        st.permute(order, 2); // skips it
        CHECK(st.field(f).size() == 0);
    }
    SUBCASE("a consumer, declared before or after the provider: stored") {
        for (bool consumer_first : {true, false}) {
            ParticleStore st;
            FieldId f = 0;
            if (consumer_first)
                st.declare("normal", {.type = FieldType::vec3f}, "consumer");
            f = st.declare("normal", {.type = FieldType::vec3f, .on_demand = true}, "provider");
            if (!consumer_first)
                st.declare("normal", {.type = FieldType::vec3f}, "consumer");
            st.drop_unconsumed();
            st.add(Kind::boundary, Vec3d::Zero());
            CHECK(st.field(f).stored());
            st.get<Vec3f>(f)[0] = Vec3f::UnitZ();
            CHECK(st.get<Vec3f>(f)[0] == Vec3f::UnitZ());
        }
    }
    SUBCASE("deciding after particles exist is an error") {
        ParticleStore st;
        st.add(Kind::fluid, Vec3d::Zero());
        CHECK_THROWS(st.drop_unconsumed());
    }
}
