// Child processes (see process.hpp).
#include "app/process.hpp"

#include "core/error.hpp"
#include "core/log.hpp"

#include <fcntl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <fstream>

namespace sabo {

extern const char* const kRunPlotScript; // scripts/plot.py, generated into plot_script.cpp

int start_child(const std::vector<std::string>& args, const std::filesystem::path& log) {
    std::vector<char*> argv;
    for (const auto& a : args)
        argv.push_back(const_cast<char*>(a.c_str()));
    argv.push_back(nullptr);
    std::fflush(nullptr);
    // The log is opened before the fork: the child of a multithreaded process may only make
    // async-signal-safe calls (dup2, execvp) before exec.
    const int fd = ::open(log.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
    const pid_t pid = fork();
    if (pid < 0) {
        if (fd >= 0)
            ::close(fd);
        throw Error("cannot start '" + args[0] + "': fork failed");
    }
    if (pid == 0) {
        // A process group of its own: a Ctrl-C at the terminal reaches the parent alone, which
        // decides what its children get (sabo sweep hands each run one SIGINT).
        setpgid(0, 0);
        if (fd >= 0) {
            dup2(fd, 1); // dup2's copies do not keep O_CLOEXEC
            dup2(fd, 2);
        }
        execvp(argv[0], argv.data());
        _exit(127);
    }
    if (fd >= 0)
        ::close(fd);
    return pid;
}

int exit_code(int wait_status) {
    return WIFEXITED(wait_status) ? WEXITSTATUS(wait_status) : 128 + WTERMSIG(wait_status);
}

int run_child(const std::vector<std::string>& args, const std::filesystem::path& log) {
    const pid_t pid = start_child(args, log);
    int status = 0;
    while (waitpid(pid, &status, 0) < 0)
        if (errno != EINTR)
            throw Error("waitpid failed for '" + args[0] + "'");
    return exit_code(status);
}

std::string self_exe() {
    std::error_code ec;
    const auto p = std::filesystem::read_symlink("/proc/self/exe", ec);
    if (ec)
        throw Error("cannot find the sabo executable (/proc/self/exe)");
    return p.string();
}

std::string python3() {
    return std::filesystem::exists("/usr/bin/python3") ? "/usr/bin/python3" : "python3";
}

bool make_run_plots(const std::filesystem::path& dir) {
    const auto script = dir / "plot.py";
    std::ofstream(script) << kRunPlotScript;
    const auto log = dir / "plot.log";
    if (run_child({python3(), script.string(), dir.string()}, log) == 0) {
        log::info("plots in {}", (dir / "plots").string());
        return true;
    }
    log::warn("no plots (python3 with matplotlib failed; see {})", log.string());
    return false;
}

namespace {

/// The command that runs OUT/open_in_paraview.py with args through pvpython, under xvfb-run
/// where there is one (Debian's ParaView renders through X); empty, with the reason in `why`,
/// where pvpython is missing.
std::vector<std::string> pvpython_command(const std::filesystem::path& dir,
                                          const std::vector<std::string>& args, std::string& why) {
    auto found = [](const char* name) {
        for (const char* d : {"/usr/bin/", "/usr/local/bin/"})
            if (std::filesystem::exists(std::string(d) + name))
                return std::string(d) + name;
        return std::string();
    };
    const std::string pv = found("pvpython"), xvfb = found("xvfb-run");
    if (pv.empty()) {
        why = "pvpython (ParaView, Debian: python3-paraview) is not installed";
        return {};
    }
    std::vector<std::string> cmd;
    // xvfb-run -a takes the first display number without a lock file from 99 on: two sabo
    // processes rendering at once (a sweep, the pier test's two runs) could both take the same
    // one, and the second pvpython then aborts on the first's server. Each process starts its
    // search at a number of its own (-n before -a: xvfb-run reads its options in order).
    if (!xvfb.empty())
        cmd = {xvfb, "-n", std::to_string(100 + getpid() % 20000), "-a", "-s",
               "-screen 0 1280x1024x24"};
    else if (!std::getenv("DISPLAY")) {
        why = "xvfb-run (Debian: xvfb) is not installed and there is no display";
        return {};
    }
    cmd.push_back(pv);
    cmd.push_back((dir / "open_in_paraview.py").string());
    cmd.insert(cmd.end(), args.begin(), args.end());
    return cmd;
}

bool run_paraview(const std::filesystem::path& dir, const std::vector<std::string>& args,
                  const std::filesystem::path& log, const std::string& what) {
    std::string why;
    const auto cmd = pvpython_command(dir, args, why);
    if (cmd.empty()) {
        std::ofstream(log) << why << "\n";
        log::warn("no {}: {}", what, why);
        return false;
    }
    // ParaView under Xvfb now and then aborts while it opens its window (SIGABRT in
    // vtkXOpenGLRenderWindow::WindowInitialize, seen about once in four pier tests, where two
    // runs render at once): a crash by a signal is tried again, twice; a script's own error is
    // not.
    int rc = 0;
    for (int attempt = 1; attempt <= 3; ++attempt) {
        rc = run_child(cmd, log);
        if (rc == 0)
            return true;
        if (rc <= 128)
            break;
        log::info("{}: pvpython ended by signal {} (attempt {} of 3)", what, rc - 128, attempt);
    }
    log::warn("no {} (pvpython failed with exit code {}; see {})", what, rc, log.string());
    return false;
}

} // namespace

bool make_run_views(const std::filesystem::path& dir) {
    if (!run_paraview(dir, {"--views", (dir / "views").string(), "--size", "960x540"},
                      dir / "views.log", "views"))
        return false;
    log::info("views in {}", (dir / "views").string());
    return true;
}

bool make_run_movie(const std::filesystem::path& dir) {
    if (!run_paraview(dir, {"--movie", (dir / "movie.gif").string(), "--size", "800x450"},
                      dir / "movie.log", "movie"))
        return false;
    log::info("movie: {}", (dir / "movie.gif").string());
    return true;
}

} // namespace sabo
