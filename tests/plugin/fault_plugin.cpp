// A test module loaded with --plugin: it injects a fault, a NaN in one particle's velocity in
// the corrector of one step ([fault] step, id), so that tests can check that the engine's
// health check stops the run at that step and names the field and the particle.
#include "module/registry.hpp"
#include "runtime/simulation.hpp"

#include <limits>

namespace {

class Fault final : public sabo::Module {
public:
    std::string name() const override { return "fault"; }
    std::string description() const override {
        return "test plugin: a NaN in one particle's velocity at one step";
    }
    void configure(sabo::Simulation&, sabo::Section root) override {
        sabo::Section s = root.table("fault");
        step_ = s.integer("step", sabo::Range::ge(0));
        id_ = static_cast<std::uint64_t>(s.integer("id", sabo::Range::ge(0)));
    }
    void declare(sabo::Declarations& d) override {
        vel_ = d.field("velocity", {.type = sabo::FieldType::vec3f, .state = true, .output = true});
        id_field_ = d.store().id_field();
        d.node("inject", sabo::stage::kPost, sabo::phase_bit(sabo::Phase::corrector))
            .writes(sabo::field_res("velocity"))
            .reads(sabo::field_res("id"))
            .body = [this](sabo::NodeContext& c) {
            if (c.step().step != step_)
                return;
            auto v = c.write<sabo::Vec3f>(vel_);
            const auto ids = c.read<sabo::ParticleId>(id_field_);
            for (std::size_t i = 0; i < v.size(); ++i)
                if (ids[i] == id_)
                    v[i][2] = std::numeric_limits<float>::quiet_NaN();
        };
    }

private:
    sabo::FieldId vel_ = 0, id_field_ = 0;
    std::int64_t step_ = 0;
    std::uint64_t id_ = 0;
};

} // namespace

extern "C" int sabo_plugin_abi() {
    return sabo::kPluginAbi;
}

extern "C" void sabo_plugin_register(sabo::Registry* r) {
    r->add("fault", [] { return std::make_unique<Fault>(); });
}
