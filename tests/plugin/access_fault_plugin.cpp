// A test module loaded with --plugin: a node that breaks its own declarations in one of four
// ways ([access_fault] mode), so that tests can check that the checked build (SABO_CHECKED)
// stops the run with a message naming the node and the resource:
//   write_field  writes field 'velocity', which it declares only read;
//   read_struct  reads the cell list through the context without declaring struct:cell_list;
//   store        reads field 'position' from the store directly, around its context;
//   handle       reads the cell list directly through the Simulation, around its context.
// Other builds compile the checks out: there the node runs (and does nothing harmful).
#include "module/registry.hpp"
#include "runtime/simulation.hpp"

namespace {

class AccessFault final : public sabo::Module {
public:
    std::string name() const override { return "access_fault"; }
    std::string description() const override {
        return "test plugin: a node that accesses what it did not declare";
    }
    void configure(sabo::Simulation& sim, sabo::Section root) override {
        sim_ = &sim;
        mode_ = root.table("access_fault")
                    .choice("mode", {"write_field", "read_struct", "store", "handle"});
    }
    void declare(sabo::Declarations& d) override {
        vel_ = d.field("velocity", {.type = sabo::FieldType::vec3f, .state = true, .output = true});
        pos_ = d.store().position_field();
        d.node("poke", sabo::stage::kPost, sabo::phase_bit(sabo::Phase::corrector))
            .reads(sabo::field_res("velocity"))
            .writes(sabo::global_res("access_fault.sum"))
            .body = [this](sabo::NodeContext& c) {
            double sum = 0;
            if (mode_ == "write_field") {
                auto v = c.write<sabo::Vec3f>(vel_); // declared read only
                sum = v.empty() ? 0.0 : double(v[0][0]);
            } else if (mode_ == "read_struct") {
                sum = double(c.read(sim_->cell_list()).binned()); // not declared
            } else if (mode_ == "store") {
                const auto x = std::as_const(sim_->store()).positions(); // around the context
                sum = x.empty() ? 0.0 : x[0][0];
            } else {
                sum = double(sim_->cells().binned()); // around the context
            }
            c.write(sum_) = sum;
        };
        if (sim_) // `sabo modules` declares without a case
            sum_ = sim_->global("access_fault.sum");
    }

private:
    sabo::Simulation* sim_ = nullptr;
    std::string mode_;
    sabo::FieldId vel_ = 0, pos_ = 0;
    sabo::Shared<double> sum_;
};

} // namespace

extern "C" int sabo_plugin_abi() {
    return sabo::kPluginAbi;
}

extern "C" void sabo_plugin_register(sabo::Registry* r) {
    r->add("access_fault", [] { return std::make_unique<AccessFault>(); });
}
