// sabo sweep: runs a case for a list of values of one case key, or bisects that key between two
// values against a failure criterion on a run.json metric ("intact_bond_fraction < 0.9").
// Every run is an independent `sabo run` process with its own output folder; up to --jobs of
// them run at once (or, with --launcher slurm, each round is one sbatch array job), and --resume
// DIR reuses the finished runs of an interrupted sweep.
#pragma once
#include <string>
#include <vector>

namespace sabo {

struct SweepOptions {
    std::string case_file;
    std::string param;                  ///< case key, e.g. bonds.alpha
    std::string values;                 ///< "a,b,c"
    std::string bisect;                 ///< "LO:HI"
    double tol = 0;                     ///< bisection stops when HI - LO <= tol
    std::string criterion;              ///< "<metric> <op> <number>", op one of < <= > >=
    std::string out_dir;                ///< default out/<case>_sweep
    int threads = 0;                    ///< --threads of each run (0: the cores / jobs)
    int jobs = 1;                       ///< runs at once on this machine
    std::string resume;                 ///< a sweep's folder to go on in
    std::string launcher = "local";     ///< local (child processes) or slurm (sbatch arrays)
    std::string sbatch;                 ///< extra sbatch options (whitespace-separated)
    int retries = 0;                    ///< a failed Slurm task is submitted again this often
    bool dry_run = false;               ///< print the first batch (the job script) and stop
    bool plots = false;                 ///< each run with --plots (its plots and views)
    std::vector<std::string> overrides; ///< extra --set for every run
    std::vector<std::string> plugins;   ///< --plugin for every run
};

/// Runs the sweep; returns the exit code (0: done, 1: an error was printed).
int sweep(const SweepOptions& o);

/// The number at a dotted path (e.g. "bonds.column.broken") under "metrics" of a run.json text;
/// NaN when absent or not a number. Exposed for tests.
double json_metric(const std::string& json, const std::string& path);

} // namespace sabo
