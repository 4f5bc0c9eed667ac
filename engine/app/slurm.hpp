// sabo sweep's Slurm launcher: a round of runs is one `sbatch --array` job whose task i runs
// tasks[i] (a `sabo run` command line) with its output in its run folder; the sweep waits for the
// array (squeue), then reads each task's Slurm state (scontrol) beside the run's own run.json.
#pragma once
#include <csignal>
#include <string>
#include <vector>

namespace sabo::slurm {

struct Task {
    std::string dir;               ///< the run's folder (its log: dir/sweep_run.log)
    std::vector<std::string> args; ///< the command the task runs
};

/// What Slurm says of a task after the array ended.
struct TaskState {
    std::string state = "UNKNOWN"; ///< JobState: COMPLETED, FAILED, CANCELLED, TIMEOUT, ...
    std::string exit_code;         ///< ExitCode "code:signal"
};

/// The job script of one array (bash; #SBATCH lines for the array, its name, the CPUs of each
/// task and where Slurm's own output goes).
std::string script(const std::vector<Task>& tasks, int cpus, const std::string& name,
                   const std::string& slurm_log);

/// The sbatch command line: --parsable, the user's options (whitespace-separated), the script.
std::vector<std::string> sbatch_command(const std::string& options, const std::string& script);

/// Submits the script (sbatch_command), waits for the array to leave the queue and returns each
/// task's state. `stop` set (a signal) cancels the job (scancel) and waits for it to end.
/// Logs of the Slurm commands go to log_dir.
std::vector<TaskState> run(const std::string& script_path, const std::string& options,
                           std::size_t tasks, const std::string& log_dir,
                           const volatile std::sig_atomic_t& stop);

/// s quoted for bash (single quotes).
std::string quote(const std::string& s);

} // namespace sabo::slurm
