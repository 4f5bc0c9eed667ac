"""Helpers for the regression tests: run the sabo executable, read its outputs."""
import csv
import json
import os
import shutil
import subprocess
import sys

SABO = os.environ.get("SABO", "sabo")
ROOT = os.environ.get("SABO_ROOT", os.path.join(os.path.dirname(__file__), "..", ".."))
OUT = os.environ.get("SABO_TEST_OUT", "/tmp/sabo-test-out")


def case(name, variant="case.toml"):
    return os.path.join(ROOT, "cases", name, variant)


def data(name):
    return os.path.join(ROOT, "tests", "data", name)


def out_dir(name):
    os.makedirs(OUT, exist_ok=True)
    d = os.path.join(OUT, name)
    shutil.rmtree(d, ignore_errors=True)
    return d


def run(args, check=True):
    """Runs sabo with args; returns the CompletedProcess (text)."""
    p = subprocess.run([SABO] + list(args), capture_output=True, text=True)
    if check and p.returncode != 0:
        sys.stderr.write(p.stdout + p.stderr)
        raise SystemExit(f"sabo {' '.join(args)} failed with {p.returncode}")
    return p


def run_concurrently(jobs, at_once=2):
    """Runs sabo once per argument list in jobs, at_once at a time (give each --threads 1 on a
    2-core machine); returns their exit codes in order, with the stderr of failed runs shown."""
    codes = [None] * len(jobs)
    pending, active = list(enumerate(jobs)), []
    while pending or active:
        while pending and len(active) < at_once:
            k, args = pending.pop(0)
            active.append((k, subprocess.Popen([SABO] + list(args), stdout=subprocess.DEVNULL,
                                               stderr=subprocess.PIPE, text=True)))
        k, q = active.pop(0)
        err = q.communicate()[1]
        codes[k] = q.returncode
        if q.returncode != 0:
            sys.stderr.write(err)
    return codes


def run_json(d):
    with open(os.path.join(d, "run.json")) as f:
        return json.load(f)


def series(path):
    with open(path) as f:
        rows = list(csv.DictReader(f))
    return {k: [float(r[k]) for r in rows] for k in rows[0]}


def block(d, b):
    """Rows of blocks.csv in run folder d for block b, as numpy arrays by column."""
    import numpy as np
    s = series(os.path.join(d, "blocks.csv"))
    idx = [i for i, x in enumerate(s["block"]) if x == b]
    return {k: np.array([v[i] for i in idx]) for k, v in s.items()}


class Checks:
    """Collects pass/fail lines and ends with 'N passed, N failed' (read by CI)."""

    def __init__(self):
        self.passed = 0
        self.failed = 0

    def check(self, ok, what):
        print(("PASS " if ok else "FAIL ") + what)
        if ok:
            self.passed += 1
        else:
            self.failed += 1

    def done(self):
        print(f"{self.passed} passed, {self.failed} failed")
        sys.exit(1 if self.failed else 0)
