// The error type every user-facing failure is reported with (bad input, unstable run, I/O).
// main() prints what() as one line and exits non-zero.
#pragma once
#include <cstdint>
#include <stdexcept>
#include <string>

namespace sabo {

/// A failure with a message fit for the user: it names the file, key, line, node or particle.
class Error : public std::runtime_error {
public:
    using std::runtime_error::runtime_error;
};

/// A failure at one particle, named by its id (e.g. the one whose time-step term fell below the
/// floor). A node may not read positions while another node writes them, so it names the id
/// only; the time loop adds the particle's kind and position once the step has stopped.
class ParticleError : public Error {
public:
    ParticleError(const std::string& what, std::uint64_t id) : Error(what), id_(id) {}
    std::uint64_t id() const { return id_; }

private:
    std::uint64_t id_;
};

} // namespace sabo
