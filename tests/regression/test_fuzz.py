"""Hostile input (issue 8): 1,000 mutated case files (random edits of valid ones) thrown at
`sabo info --calibrate 2` (set-up and the first two steps of every case it accepts) and
`sabo run --end-time 0`. No crash (a signal, an exit code other than 0 or 1),
no hang (20 s each), no sanitizer report (`run` uses SABO_FUZZ, a sanitizer build of sabo, as
CI runs it; `info`, whose set-up `run` repeats, the release build); every rejection is one line `sabo: error: ...` that names the case file, a key or
the quantity that is wrong.

The edits: delete, duplicate or swap lines; replace a value by another type, 0, a negative, a
huge or tiny number, nan or inf; rename a key or a section; cut the file short; insert junk.
Each process may make at most 200,000 particles (case.max_particles, via --set), so that an
edit of dp or of a fill's size cannot make a case too big for the test machine: going past it
is itself a rejection that must name the problem."""
import os
import random
import re
import shutil
import subprocess
import time
from concurrent.futures import ThreadPoolExecutor

from common import OUT, ROOT, SABO, Checks, out_dir

c = Checks()
BIN = os.environ.get("SABO_FUZZ") or SABO
N = int(os.environ.get("SABO_FUZZ_CASES", "1000"))
SEEDS = [("still_tank", "case.toml"), ("bonded_column", "cantilever.toml"),
         ("bonded_column", "case.toml"), ("pier", "coarse.toml"), ("valley", "coarse.toml"),
         ("floating_block", "case.toml"), ("poiseuille", "case.toml")]
work = out_dir("fuzz")
rng = random.Random(int(os.environ.get("SABO_FUZZ_SEED", "2026")))

VALUES = ["0", "-1", "-0.5", "1e308", "-1e308", "1e-300", "nan", "inf", "-inf", "1e9", "3",
          '"text"', "true", "[]", "[1, 2]", "[1e9, 1e9, 1e9]", "{}", '""', "[[1]]", "0.0001"]
JUNK = ["[", "]", "=", "[[", "\"", "'''", "x = ", "[case", "==", "\x00", "é", "#", "{a=1"]


def mutate(lines):
    """One to three edits: mostly of values (so that most files still parse and reach the
    modules' checks), sometimes of the structure or the syntax."""
    lines = list(lines)
    for _ in range(rng.choice([1, 1, 2, 3])):
        if not lines:
            break
        keyed = [i for i, l in enumerate(lines) if "=" in l and not l.lstrip().startswith("#")]
        op = rng.choices(range(9), weights=[8, 8, 4, 25, 15, 10, 10, 8, 12])[0]
        i = rng.choice(keyed) if op in (3, 4, 5, 6) and keyed else rng.randrange(len(lines))
        line = lines[i]
        if op == 0:
            del lines[i]
        elif op == 1:
            lines.insert(i, line)
        elif op == 2:
            j = rng.randrange(len(lines))
            lines[i], lines[j] = lines[j], lines[i]
        elif op in (3, 4, 5) and "=" in line:
            key, _, val = line.partition("=")
            nums = list(re.finditer(r"-?\d+\.?\d*(e-?\d+)?", val))
            if op in (3, 4) and nums:  # one number of the value changed
                m = rng.choice(nums)
                val = val[:m.start()] + rng.choice(VALUES[:12] + VALUES[-1:]) + val[m.end():]
            else:  # the whole value replaced
                val = " " + rng.choice(VALUES)
            lines[i] = key + "=" + val
        elif op == 6 and "=" in line:  # a renamed key (a typo)
            key, _, val = line.partition("=")
            k = key.strip()
            if k:
                p = rng.randrange(len(k))
                k = k[:p] + rng.choice("xq_") + k[p + 1:]
            lines[i] = k + " =" + val
        elif op == 7:  # a renamed or broken section
            heads = [j for j, l in enumerate(lines) if l.startswith("[")]
            if heads:
                j = rng.choice(heads)
                lines[j] = rng.choice(["[nosuch]", "[case]", "[[fluid.box]]", lines[j][:-1],
                                       "[sph.x]", "[[structure]]", "[domain]"])
        else:  # junk, or the file cut short here
            if rng.random() < 0.5:
                lines.insert(i, rng.choice(JUNK))
            else:
                lines = lines[:i] + [line[: rng.randrange(len(line) + 1)]]
    return lines


def make(k):
    """Case k: its seed folder copied and the mutated file written (in the main thread, so the
    edits are the same on every run of the test)."""
    name, variant = SEEDS[k % len(SEEDS)]
    src = os.path.join(ROOT, "cases", name)
    d = os.path.join(work, f"c{k:04d}")
    shutil.copytree(src, d, ignore=shutil.ignore_patterns("*.py", "*.md"))
    lines = open(os.path.join(src, variant), encoding="utf-8").read().split("\n")
    path = os.path.join(d, "fuzz.toml")
    with open(path, "w", encoding="utf-8", errors="replace") as f:
        f.write("\n".join(mutate(lines)))
    return k, d, path


def one(job):
    k, d, path = job
    out = []
    # `run --end-time 0` (set-up and the t = 0 outputs: everything `info` does and more) with
    # the sanitizer build; `info` with the release build (the sanitizer's start-up, 0.15 s a
    # process, would double the test's time for no code that run does not cover).
    for binary, args in ((SABO, ["info", path, "--calibrate", "2"]),
                         (BIN, ["run", path, "--end-time", "0", "--quiet", "--out",
                                os.path.join(d, "out")])):
        t0 = time.time()
        try:
            p = subprocess.run([binary] + args + ["--set", "case.max_particles=200000"],
                               capture_output=True, text=True, timeout=20,
                               errors="replace")
            out.append((args[0], p.returncode, p.stderr, time.time() - t0))
        except subprocess.TimeoutExpired:
            out.append((args[0], "timeout", "", time.time() - t0))
    return k, d, path, out


crashes, hangs, sanitizer, unnamed, rejected, accepted, parsed = [], [], [], [], 0, 0, 0
t_start = time.time()
jobs = [make(k) for k in range(N)]
findings = os.path.join(work, "findings")
os.makedirs(findings, exist_ok=True)
with ThreadPoolExecutor(max_workers=2) as ex:
    for k, d, path, results in ex.map(one, jobs):
        n_bad = len(crashes) + len(hangs) + len(sanitizer) + len(unnamed)
        for cmd, rc, err, secs in results:
            if rc == "timeout":
                hangs.append(f"case {k} {cmd}")
                continue
            if "Sanitizer" in err or "runtime error:" in err:
                sanitizer.append(f"case {k} {cmd}: " + err.strip().splitlines()[0][:200])
            if rc not in (0, 1):
                crashes.append(f"case {k} {cmd}: exit {rc}: {err.strip()[-200:]}")
            elif rc == 1:
                rejected += 1
                last = err.strip().splitlines()[-1] if err.strip() else ""
                parsed += "Error while parsing" not in last
                # Names the problem: the file (with a line or key), a key path, a section or
                # an option, after the common prefix.
                ok = last.startswith("sabo: error: ") and (
                    "fuzz.toml" in last or re.search(r"[a-z_]+\.[a-z_]+|'[^']+'|--[a-z]", last))
                if not ok:
                    unnamed.append(f"case {k} {cmd}: {last[:200]}")
            else:
                accepted += 1
            if os.environ.get("SABO_FUZZ_SHOW") and rc == 1:
                print("  ", cmd, (err.strip().splitlines() or [""])[-1][:230])
        if len(crashes) + len(hangs) + len(sanitizer) + len(unnamed) > n_bad:
            shutil.copy(path, os.path.join(findings, f"c{k:04d}.toml"))  # kept to reproduce
        shutil.rmtree(d, ignore_errors=True)
secs = time.time() - t_start
c.check(not crashes, f"{N} mutated cases x 2 commands: no crash ({len(crashes)}){': ' + '; '.join(crashes[:3]) if crashes else ''}")
c.check(not hangs, f"no hang over 20 s ({len(hangs)}){': ' + ', '.join(hangs[:5]) if hangs else ''}")
c.check(not sanitizer, f"no sanitizer report ({'sanitizer build' if os.environ.get('SABO_FUZZ') else 'release build: none can appear'}; {len(sanitizer)}){': ' + '; '.join(sanitizer[:3]) if sanitizer else ''}")
c.check(not unnamed, f"every one of the {rejected} rejections names the problem{': ' + '; '.join(unnamed[:4]) if unnamed else ''}")
print(f"{accepted} commands accepted, {rejected} rejected ({parsed} of them after the TOML "
      f"parsed, by sabo's own checks), {secs:.0f} s")
c.check(accepted + parsed >= N, f"most edits reach sabo's checks: {accepted + parsed} of {2 * N} "
                                "commands parsed (the fuzz is not only of the TOML parser)")
c.done()
