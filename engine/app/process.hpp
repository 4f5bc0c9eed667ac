// Child processes of the CLI: `sabo sweep`'s runs and the matplotlib scripts that draw plots.
#pragma once
#include <filesystem>
#include <string>
#include <vector>

namespace sabo {

/// Runs args[0] (searched in PATH) with args in its own process, stdout and stderr to `log`;
/// returns its exit status (128 + signal if it was killed, 127 if it could not start).
int run_child(const std::vector<std::string>& args, const std::filesystem::path& log);

/// Starts args[0] as run_child does and returns its pid without waiting.
int start_child(const std::vector<std::string>& args, const std::filesystem::path& log);

/// An exit status as run_child returns it, from waitpid's status word.
int exit_code(int wait_status);

/// This executable's path (/proc/self/exe).
std::string self_exe();

/// Debian's /usr/bin/python3 (where python3-matplotlib and python3-h5py load), else python3.
std::string python3();

/// Writes the run plots of an output folder (scripts/plot.py, compiled into sabo) as
/// DIR/plots/*.png, leaving a copy of the script as DIR/plot.py; log in DIR/plot.log.
/// Returns false (after a warning on stderr) when python3 or matplotlib failed.
bool make_run_plots(const std::filesystem::path& dir);

/// Renders the run's views (OUT/views/arrival.png, peak.png, end.png and views.json) through
/// OUT/open_in_paraview.py in pvpython (under xvfb-run); log, or why not, in OUT/views.log.
/// Returns false (after a warning) where ParaView is missing or failed.
bool make_run_views(const std::filesystem::path& dir);

/// OUT/movie.gif of every snapshot, the same way (log in OUT/movie.log).
bool make_run_movie(const std::filesystem::path& dir);

} // namespace sabo
