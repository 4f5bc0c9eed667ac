// The template module's kernel against values worked out by hand.
#define DOCTEST_CONFIG_IMPLEMENT_WITH_MAIN
#include "speed_kernel.hpp"

#include <doctest/doctest.h>

#include <vector>

TEST_CASE("speeds: scale |v| for fluid particles, zero for the others, and the largest") {
    const std::vector<std::uint8_t> kind{0, 1, 0};
    const std::vector<sabo::Vec3f> vel{{3, 4, 0}, {10, 0, 0}, {0, 0, -1}};
    std::vector<float> speed(3, -1.0f);
    const double top = speed_template::speeds(kind, vel, 2.0, speed);
    CHECK(speed[0] == 10.0f); // 2 * |(3, 4, 0)|
    CHECK(speed[1] == 0.0f);  // a wall particle: not the fluid's
    CHECK(speed[2] == 2.0f);
    CHECK(top == 10.0); // the wall's 20 does not count
}
