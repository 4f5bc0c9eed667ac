// The message of the sabo::Error a call throws, or "" when it throws none: for the unit tests
// that check what an error says.
#pragma once
#include "core/error.hpp"

#include <string>

namespace sabo::test {

inline std::string error_of(auto&& f) {
    try {
        f();
    } catch (const Error& e) {
        return e.what();
    }
    return {};
}

} // namespace sabo::test
