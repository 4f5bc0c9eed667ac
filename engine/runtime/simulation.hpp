// The simulation: case set-up through modules, the derived step graphs of the two symplectic
// half-steps, the time loop, outputs and run.json. Physics lives in modules; this file has none.
#pragma once
#include "graph/program.hpp"
#include "io/output.hpp"
#include "module/registry.hpp"
#include "neighbor/cell_list.hpp"
#include "neighbor/verlet_list.hpp"
#include "profile/profiler.hpp"

#include <functional>
#include <limits>
#include <map>
#include <memory>
#include <optional>
#include <set>
#include <typeindex>

namespace sabo {

/// A time-step limit that a module computes every half-step, before C_CFL is applied. The
/// module's node declares writes(global_res("dt_limit.<term>")) and fills it; the CFL reduction
/// reads every registered limit and names the term (and particle) that bound.
struct DtLimit {
    double dt = std::numeric_limits<double>::infinity();
    std::uint64_t id = std::numeric_limits<std::uint64_t>::max(); ///< id of the limiting particle
};

struct RunOptions {
    std::filesystem::path out_dir;      ///< empty: out/<case name>
    std::vector<std::string> overrides; ///< --set key.path=value
    std::optional<double> end_time;
    std::optional<std::int64_t> max_steps; ///< stop after this many steps of this run (tests)
    std::filesystem::path resume;          ///< checkpoint to continue from (--resume)
    std::string trace;                     ///< Chrome trace path, empty for none
    std::string executor = "graph";        ///< graph | staged
    bool quiet = false;
    bool write_output = true; ///< false: no files at all (bench, info)
    int threads = 0;          ///< recorded in run.json (the arena is made by the caller)
};

class Simulation {
public:
    Simulation(const Registry& registry, Config config, RunOptions options);
    ~Simulation();

    /// Reads the case, creates modules, particles and initial values, derives the graphs.
    /// Throws Error for bad input before anything is written.
    void setup();
    /// Runs the time loop to the end time (or max_steps), writing outputs. Returns true on
    /// completion, false when SIGINT/SIGTERM stopped it after a step (run.json "interrupted",
    /// last snapshot written); a failure writes run.json with status "failed" and rethrows.
    bool run();

    // --- for modules -------------------------------------------------------------------
    Config& config() { return config_; }
    const Config& config() const { return config_; }
    ParticleStore& store() { return store_; }
    const ParticleStore& store() const { return store_; }
    const Domain& domain() const { return domain_; }
    const CellGrid& grid() const { return grid_; }
    /// The neighbour lists (case.neighbor_list = "verlet"), or null.
    const VerletList* neighbor_list() const { return verlet_.get(); }
    /// The cell list, outside the step graph (a node reads it as "struct:cell_list", through
    /// cell_list(); the checked build refuses this during a step).
    const CellList& cells() const {
        checked::outside_step("the cell list");
        return cells_;
    }
    /// Outside a step: the current positions and kinds binned into a cell list, for a hook that
    /// reads cells between steps (the probes). Between steps the step's list holds the
    /// corrector's binning of the half-step positions, with particles excluded since still in
    /// it. Without neighbour lists this bins the step's list itself (the next step bins again
    /// before any node reads it, so the steps see what they would have); with them, a list of
    /// its own, so that the step's cells stay those of the neighbour list's build.
    const CellList& rebin_cells();
    /// The cell list as the resource "struct:cell_list" (NodeContext::read).
    Shared<const CellList> cell_list() const { return {struct_res("cell_list"), cells_}; }
    const std::string& case_name() const { return case_name_; }
    const std::filesystem::path& out_dir() const { return out_dir_; }
    bool writes_output() const { return options_.write_output; }
    double time() const { return time_; }
    std::int64_t step() const { return step_; }
    double end_time() const { return end_time_; }
    /// In a run resumed from a checkpoint, the checkpoint's time (series files keep their rows
    /// up to it, CsvWriter); empty otherwise.
    std::optional<double> resumed_at() const { return resumed_at_; }

    /// Named scalar parameters modules publish for each other at configure time (dp, h, c0...).
    void set_param(const std::string& name, double v) { params_[name] = v; }
    double param(const std::string& name) const;
    bool has_param(const std::string& name) const { return params_.count(name) != 0; }
    /// A named global scalar that nodes read and write, as the resource "global:<name>" (made
    /// on first use; the address is stable).
    Shared<double> global(const std::string& name) { return {global_res(name), globals_[name]}; }
    /// Removes the particles for which drop(i) is true, keeping the others in order. For set-up
    /// only (resolve_overlaps); returns how many were removed.
    std::size_t remove_particles(const std::function<bool(Index)>& drop);
    /// A named object that modules share (e.g. the blocks module's body table, which the bonds
    /// module reads and adds forces to). Made default-constructed on first use by either side, so
    /// the order of configure() calls does not matter; every use must name the same type.
    template <class T> T& shared(const std::string& name) {
        auto it = shared_.find(name);
        if (it == shared_.end())
            it = shared_.emplace(name, SharedObject{typeid(T), std::make_shared<T>()}).first;
        else if (it->second.type != std::type_index(typeid(T)))
            throw Error("shared object '" + name + "' is used as two different types");
        return *static_cast<T*>(it->second.object.get());
    }
    /// Registers a named time-step limit (call in configure()), the resource
    /// "global:dt_limit.<term>" that the module's node writes.
    Shared<DtLimit> add_dt_limit(const std::string& term);
    /// The registered limits, as the resources the CFL reduction reads.
    std::vector<std::pair<std::string, Shared<const DtLimit>>> dt_limits() const;
    /// Interaction radius of the cell list; the largest asked for wins. Call in configure().
    void require_radius(double r) { radius_ = std::max(radius_, r); }

    // --- for the CLI, tests and bench ---------------------------------------------------
    const std::vector<std::unique_ptr<Module>>& modules() const { return modules_; }
    const std::vector<NodeSpec>& node_specs() const { return specs_; }
    const Dag& dag(Phase p) const {
        return p == Phase::predictor ? programs_[0]->dag() : programs_[1]->dag();
    }
    Profiler& profiler() { return profiler_; }
    std::int64_t steps_done() const { return step_; }
    double stepping_seconds() const { return step_ns_ * 1e-9; }
    std::size_t excluded() const { return excluded_; }
    /// Runs n steps without output (bench): returns the stepping wall seconds.
    double advance(std::int64_t n);
    /// run.json content so far.
    toml::table summary(const std::string& status, const std::string& reason) const;
    /// The run.json last written (report.html is drawn from it again after the plots).
    const toml::table& last_summary() const { return last_summary_; }

private:
    void read_engine_keys(Section root);
    void order_modules(Section case_section);
    void build_graphs();
    void one_step();
    void resort();
    /// After each step: the first non-finite value of any stored field (at a particle of a kind
    /// the field is for) stops the run, naming the field, step, time and particle.
    void check_health();
    /// "particle id N (kind) at (x, y, z)" for store index i.
    std::string describe_particle(std::size_t i) const;
    /// After each step: losing more than case.max_excluded_fraction of the initial fluid
    /// stops the run.
    void check_excluded() const;
    /// A snapshot now: with overlap (and case.output_overlap), copied and written beside the
    /// next steps; else written before this returns.
    void output(bool overlap);
    /// The particles as a snapshot. copy: it owns its values (the step may go on while it is
    /// written); else its arrays read the store and it must be written before the store
    /// changes (SnapshotWriter::write_now).
    Snapshot make_snapshot(bool copy);
    void progress(bool force);
    void write_run_json(const std::string& status, const std::string& reason);
    /// Writes out_dir/checkpoint.h5 (flushes the snapshot writer first, so that its index
    /// names only complete files).
    void write_checkpoint();
    /// Continues from options_.resume: fields, time-step state, globals, modules' states.
    void restore_checkpoint();
    /// The case's parameters as "path = value" lines, without the keys a resumed run may
    /// change (end time, checkpoint intervals).
    std::string resumable_parameters() const;
    /// The engine's time-step and output-schedule state, for both directions of a checkpoint.
    template <class IO, class Self> static void carried(IO io, Self& s);

    const Registry& registry_;
    Config config_;
    RunOptions options_;
    ParticleStore store_;
    Declarations decl_{store_};
    struct SharedObject {
        std::type_index type;
        std::shared_ptr<void> object;
    };
    // Before modules_: modules hold pointers into shared objects, so these outlive them.
    std::map<std::string, SharedObject> shared_;
    Domain domain_;
    CellGrid grid_;
    CellList cells_;
    CellList hook_cells_; ///< rebin_cells()'s with neighbour lists
    /// case.neighbor_list = "verlet": the pair drivers' lists, attached to cells_.
    std::unique_ptr<VerletList> verlet_;
    double neighbor_skin_ = 0;
    std::vector<std::unique_ptr<Module>> modules_;
    std::vector<NodeSpec> specs_;
    std::vector<std::unique_ptr<PhaseProgram>> programs_;
    std::vector<std::unique_ptr<StepGraph>> graphs_;
    std::vector<std::unique_ptr<StagedExecutor>> staged_;
    Profiler profiler_;
    std::unique_ptr<SnapshotWriter> writer_;
    std::map<std::string, double> params_;
    std::map<std::string, double> globals_;
    std::map<std::string, DtLimit> dt_limits_;

    std::string case_name_;
    toml::table last_summary_; ///< written as run.json last
    std::filesystem::path out_dir_;
    double radius_ = 0;
    double end_time_ = 1;
    double output_interval_ = 0.1;
    bool output_overlap_ = true;
    bool fuse_pairs_ = true;
    std::string neighbor_list_ = "cells";
    double sample_interval_ = 0.1;
    std::int64_t sort_interval_ = 10;
    bool sort_pending_ = false; ///< a re-sort waits for the neighbour list's rebuild (one_step)
    double time_ = 0, dt_ = 0, dt_initial_ = 0;
    std::int64_t step_ = 0;
    double next_output_ = 0, next_sample_ = 0, last_output_time_ = -1;
    double checkpoint_interval_ = 0, checkpoint_wall_interval_ = 0;
    double next_checkpoint_ = std::numeric_limits<double>::infinity();
    std::int64_t last_checkpoint_ns_ = 0;
    std::optional<double> resumed_at_;
    double run_start_time_ = 0; ///< simulated time when this process's loop began
    double max_excluded_fraction_ = 0.1;
    double max_particles_ = 0; ///< case.max_particles, 0: what fits in the machine's memory
    double particle_steps_ = 0;
    int snapshot_index_ = 0;
    std::size_t excluded_ = 0;
    std::map<Kind, std::size_t> initial_counts_;
    std::int64_t step_ns_ = 0;
    std::int64_t wall_start_ = 0;
    std::int64_t last_progress_ = 0;
    double last_progress_report_time_ = 0;
    bool tty_ = false;
};

} // namespace sabo
