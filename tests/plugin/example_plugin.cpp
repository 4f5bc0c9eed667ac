// An out-of-tree module loaded with --plugin: it adds a node that computes the fluid's kinetic
// energy each half-step (a reduction that overlaps integration) and reports its last value.
#include "module/registry.hpp"
#include "runtime/simulation.hpp"

namespace {

class KineticEnergy final : public sabo::Module {
public:
    std::string name() const override { return "example"; }
    std::string description() const override { return "example plugin: fluid kinetic energy"; }
    void configure(sabo::Simulation& sim, sabo::Section) override {
        mass_ = sim.param("mass");
        energy_ = sim.global("example.kinetic_energy");
    }
    void declare(sabo::Declarations& d) override {
        vel_ = d.field("velocity", {.type = sabo::FieldType::vec3f, .state = true, .output = true});
        kind_ = d.store().kind_field();
        d.node("kinetic_energy", sabo::stage::kReduce)
            .reads(sabo::field_res("velocity"))
            .reads(sabo::field_res("kind"))
            .writes(sabo::global_res("example.kinetic_energy"))
            .body = [this](sabo::NodeContext& c) {
            auto v = c.read<sabo::Vec3f>(vel_);
            auto k = c.read<std::uint8_t>(kind_);
            double e = 0;
            for (std::size_t i = 0; i < v.size(); ++i)
                if (k[i] == 0)
                    e += 0.5 * mass_ * double(v[i].squaredNorm());
            c.write(energy_) = e;
        };
    }
    void report(const sabo::Simulation&, toml::table& m) override {
        m.insert("example_kinetic_energy", *energy_);
    }

private:
    sabo::FieldId vel_ = 0, kind_ = 0;
    double mass_ = 0;
    sabo::Shared<double> energy_; ///< global:example.kinetic_energy
};

} // namespace

extern "C" int sabo_plugin_abi() {
#ifdef SABO_EXAMPLE_WRONG_ABI
    return sabo::kPluginAbi + 1000;
#else
    return sabo::kPluginAbi;
#endif
}

extern "C" void sabo_plugin_register(sabo::Registry* r) {
    r->add("example", [] { return std::make_unique<KineticEnergy>(); });
}
