// sabo sweep's Slurm launcher (see slurm.hpp).
#include "app/slurm.hpp"

#include "app/process.hpp"

#include "core/error.hpp"
#include "core/log.hpp"

#include <chrono>
#include <filesystem>
#include <fstream>
#include <regex>
#include <sstream>
#include <thread>

namespace sabo::slurm {
namespace {

/// Runs a Slurm command, its output in log_dir/<name>.log; returns the exit code and the text.
std::pair<int, std::string> capture(const std::vector<std::string>& args,
                                    const std::string& log_dir, const std::string& name) {
    const auto log = std::filesystem::path(log_dir) / (name + ".log");
    const int rc = run_child(args, log);
    std::ifstream in(log);
    std::stringstream text;
    text << in.rdbuf();
    return {rc, text.str()};
}

} // namespace

std::string quote(const std::string& s) {
    std::string o = "'";
    for (char c : s)
        o += c == '\'' ? std::string("'\\''") : std::string(1, c);
    return o + "'";
}

std::string script(const std::vector<Task>& tasks, int cpus, const std::string& name,
                   const std::string& slurm_log) {
    std::ostringstream s;
    s << "#!/bin/bash\n"
      << "# sabo sweep: one array task per run; the run's own log is its folder's sweep_run.log.\n"
      << "#SBATCH --job-name=" << name << "\n"
      << "#SBATCH --array=0-" << tasks.size() - 1 << "\n"
      << "#SBATCH --ntasks=1\n"
      << "#SBATCH --cpus-per-task=" << cpus << "\n"
      << "#SBATCH --output=" << slurm_log << "\n"
      << "set -u\n"
      << "case \"$SLURM_ARRAY_TASK_ID\" in\n";
    for (std::size_t i = 0; i < tasks.size(); ++i) {
        s << "  " << i << ")\n    mkdir -p " << quote(tasks[i].dir) << "\n    exec";
        for (const auto& a : tasks[i].args)
            s << " " << quote(a);
        s << " > " << quote(tasks[i].dir + "/sweep_run.log") << " 2>&1\n    ;;\n";
    }
    s << "esac\necho \"sabo sweep: no run for array task $SLURM_ARRAY_TASK_ID\" >&2\nexit 2\n";
    return s.str();
}

std::vector<std::string> sbatch_command(const std::string& options, const std::string& script) {
    std::vector<std::string> args{"sbatch", "--parsable"};
    std::istringstream ss(options);
    for (std::string o; ss >> o;)
        args.push_back(o);
    args.push_back(script);
    return args;
}

std::vector<TaskState> run(const std::string& script_path, const std::string& options,
                           std::size_t tasks, const std::string& log_dir,
                           const volatile std::sig_atomic_t& stop) {
    const auto stem = std::filesystem::path(script_path).stem().string();
    const auto [rc, out] = capture(sbatch_command(options, script_path), log_dir, stem + ".sbatch");
    // --parsable: "<job id>[;<cluster>]" on the first line.
    static const std::regex id_re(R"(^\s*(\d+))");
    std::smatch m;
    if (rc != 0 || !std::regex_search(out, m, id_re))
        throw Error("sweep: sbatch failed (exit " + std::to_string(rc) +
                    "): " + out.substr(0, 400) + " (see " + log_dir + "/" + stem + ".sbatch.log)");
    const std::string job = m[1];
    log::info("sweep: Slurm job {}: {} array task{} ({})", job, tasks, tasks == 1 ? "" : "s",
              script_path);
    // Waits while squeue lists the job; a stop cancels it (its runs get SIGTERM from Slurm and
    // write run.json "interrupted").
    bool cancelled = false;
    for (;;) {
        if (stop && !cancelled) {
            capture({"scancel", job}, log_dir, stem + ".scancel");
            cancelled = true;
        }
        const auto [qrc, q] =
            capture({"squeue", "-h", "-j", job, "-o", "%i"}, log_dir, stem + ".squeue");
        if (qrc != 0 || q.find_first_not_of(" \n") == std::string::npos)
            break; // gone from the queue (or already purged: unknown to squeue)
        std::this_thread::sleep_for(std::chrono::milliseconds(500));
    }
    std::vector<TaskState> states(tasks);
    const auto [src, show] =
        capture({"scontrol", "show", "job", "-o", job}, log_dir, stem + ".scontrol");
    if (src == 0) {
        static const std::regex task_re(R"(ArrayTaskId=(\d+))"), state_re(R"(JobState=(\S+))"),
            exit_re(R"(ExitCode=(\S+))");
        std::istringstream lines(show);
        for (std::string line; std::getline(lines, line);) {
            std::smatch t, s, e;
            if (!std::regex_search(line, t, task_re) || !std::regex_search(line, s, state_re))
                continue;
            const std::size_t k = std::stoul(t[1]);
            if (k >= tasks)
                continue;
            states[k].state = s[1];
            if (std::regex_search(line, e, exit_re))
                states[k].exit_code = e[1];
        }
    }
    return states;
}

} // namespace sabo::slurm
