"""An installed sabo builds out-of-tree modules: `cmake --install` of this build into a temporary
prefix gives bin/sabo, lib/libsabo_engine.so, include/sabo and a CMake package; a copy of
examples/module_template (outside the source tree) configures against that prefix alone, builds,
passes its own unit test, and its module runs as a plugin of the installed sabo: its node shows in
`sabo graph` and in the profile, its field in the snapshots, its case key changes its metric.
Exporting the engine under another name than sabo::engine made the configure step fail."""
import json
import os
import shutil
import subprocess

from common import ROOT, Checks, case, out_dir

c = Checks()
build = os.environ["SABO_BUILD_DIR"]
cmake = os.environ.get("SABO_CMAKE", "cmake")
ctest = os.environ.get("SABO_CTEST", "ctest")
d = out_dir("install")
prefix = os.path.join(d, "prefix")


def sh(args, **kw):
    p = subprocess.run(args, capture_output=True, text=True, **kw)
    if p.returncode != 0:
        print(p.stdout[-3000:] + p.stderr[-3000:])
    return p


p = sh([cmake, "--install", build, "--prefix", prefix])
files = ["bin/sabo", "lib/libsabo_engine.so", "include/sabo/module/registry.hpp",
         "lib/cmake/sabo/saboConfig.cmake", "lib/cmake/sabo/saboConfigVersion.cmake"]
c.check(p.returncode == 0 and all(os.path.exists(os.path.join(prefix, f)) for f in files),
        f"cmake --install: {', '.join(files)}")

# The template, copied out of the tree, against the prefix alone.
src = os.path.join(d, "module_template")
shutil.copytree(os.path.join(ROOT, "examples", "module_template"), src)
tb = os.path.join(d, "build-template")
p = sh([cmake, "-S", src, "-B", tb, "-DCMAKE_PREFIX_PATH=" + prefix,
        "-DCMAKE_EXPORT_COMPILE_COMMANDS=ON"])
abi = [l for l in p.stdout.splitlines() if "plugin ABI" in l]
c.check(p.returncode == 0 and abi and prefix in abi[0], f"configured: {abi[0].strip() if abi else p.stderr[-300:]}")
p = sh([cmake, "--build", tb, "-j2"])
commands = open(os.path.join(tb, "compile_commands.json")).read()
root = os.path.realpath(ROOT)
c.check(p.returncode == 0 and root + "/engine" not in commands and "include/sabo" in commands,
        "built, with the prefix's headers and no path into the source tree")
p = sh([ctest, "--test-dir", tb])
c.check(p.returncode == 0 and "100% tests passed" in p.stdout, "the template's unit test passes")

sabo = os.path.join(prefix, "bin", "sabo")
plugin = os.path.join(tb, "libsabo_speed.so")
mods = '["sph", "boundary", "symplectic", "cfl", "probes", "speed"]'
p = sh([sabo, "--plugin", plugin, "graph", case("still_tank"), "--set", f"case.modules={mods}"])
c.check(p.returncode == 0 and "speed.compute" in p.stdout, "the template's node is in the derived graph")
metrics = {}
for scale in (1, 2):
    o = os.path.join(d, f"run_scale{scale}")
    p = sh([sabo, "--plugin", plugin, "run", case("still_tank"), "--out", o, "--quiet", "--steps",
            "20", "--set", f"case.modules={mods}", "--set", f"speed.scale={scale}"])
    r = json.load(open(os.path.join(o, "run.json"))) if p.returncode == 0 else {}
    metrics[scale] = r.get("metrics", {}).get("max_speed", 0)
    calls = r.get("profile", {}).get("speed.compute", {}).get("calls")
    c.check(p.returncode == 0 and calls == 40, f"scale {scale}: speed.compute ran {calls} times")
c.check(metrics[1] > 0 and abs(metrics[2] - 2 * metrics[1]) < 1e-6 * metrics[2],
        f"max_speed {metrics[1]:.6g} at scale 1, {metrics[2]:.6g} at scale 2 (twice: the case key works)")
xdmf = open(os.path.join(d, "run_scale1", "particles.xdmf")).read()
c.check('Name="speed"' in xdmf, "its field is in the snapshots (particles.xdmf names 'speed')")
c.done()
