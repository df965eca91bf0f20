#!/usr/bin/python3
"""Runs the reading commands of the anatomesh CLI over a malformed-input corpus (make_corpus.py).

    /usr/bin/python3 tests/fuzz/sweep.py --cli build/release/apps/anatomesh/anatomesh \
        --corpus build/release/fuzz-corpus [--mode ctest|full] [--jobs 2] [--report out.json]

Every run gets a fresh output folder, a wall-clock timeout, an address-space limit and no core
file. A run passes when:
  - a case that must be refused ("error") exits 1 or 2 with exactly one message line on stderr
    that names one of the case's files, leaves nothing in its output folder, is not killed by a
    signal or a sanitizer, does not time out and stays under the memory bound;
  - a valid control ("ok") exits 0 and writes its output;
  - an "either" case (refusing and reading are both right) obeys the rules of the outcome it chose.
Lines that are empty or start with "anatomesh: warning" are not counted; the CLI runs with
--quiet, so progress and information lines do not appear.

--mode ctest runs every case through `info`, every third refused case through one more command
and every valid control through `convert` and one more command, the extra commands chosen in
rotation (deterministic), so that the whole run fits in a few minutes on two cores. --mode full
runs every command on every case.
Exit status: 0 when every run passes, 1 otherwise (the failures are listed), 2 on a usage error.
"""

import argparse
import collections
import json
import os
import re
import resource
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor

GIB = 1024 ** 3

# Commands per kind: {in}, {out} (a file in the run's fresh output folder), {ref_image}, {ref_mesh}.
# "out" names the output file the command must leave on success (None: prints only).
IMAGE_COMMANDS = {
    "info": (["info", "{in}"], None),
    "convert": (["convert", "{in}", "{out}/o.nii.gz"], "o.nii.gz"),
    "slices": (["slices", "{in}", "{out}/o.png"], "o.png"),
    "surface": (["surface", "{in}", "{out}/o.vtp"], "o.vtp"),
    "gaussian": (["filter", "gaussian", "{in}", "{out}/o.nii.gz", "--sigma", "1"], "o.nii.gz"),
    "threshold": (["segment", "threshold", "{in}", "{out}/o.nii.gz", "--otsu"], "o.nii.gz"),
    "components": (["components", "{in}", "{out}/o.nii.gz"], "o.nii.gz"),
    "morph": (["morph", "dilate", "{in}", "{out}/o.nii.gz", "--radius", "1"], "o.nii.gz"),
}
MESH_COMMANDS = {
    "info": (["info", "{in}"], None),
    "convert": (["convert", "{in}", "{out}/o.vtp"], "o.vtp"),
    "compare": (["compare", "{in}", "{ref_mesh}"], None),
    "overlay": (["overlay", "{ref_image}", "{in}", "{out}/o.png"], "o.png"),
}
COMMANDS = {"image": IMAGE_COMMANDS, "mesh": MESH_COMMANDS}
# A single 2D slice has no surface: a refusal there is the documented answer, not a failure.
SURFACE_2D_FORMATS = {"png", "tiff"}

CLASSES = ["crash", "sanitizer", "hang", "memory", "silent-success", "valid-refused", "bad-exit",
           "no-message", "multi-line", "no-filename", "partial-output", "missing-output"]


def _limits(as_bytes):
    def apply():
        resource.setrlimit(resource.RLIMIT_AS, (as_bytes, as_bytes))
        resource.setrlimit(resource.RLIMIT_CORE, (0, 0))
        resource.setrlimit(resource.RLIMIT_FSIZE, (GIB, GIB))
        os.setsid()
    return apply


def run_one(job):
    """Runs one command; returns the job with rc, signal, seconds, peak RSS, stderr and outputs."""
    argv, timeout, as_bytes, work = job["argv"], job["timeout"], job["as_bytes"], job["work"]
    out_dir = tempfile.mkdtemp(prefix="run-", dir=work)
    argv = [a.replace("{out}", out_dir) for a in argv]
    env = dict(os.environ)
    # A sanitizer build (the asan preset) reports through exit codes the sweep can tell apart.
    env["ASAN_OPTIONS"] = "exitcode=86:detect_leaks=0:allocator_may_return_null=1"
    env["UBSAN_OPTIONS"] = "halt_on_error=1:exitcode=87:print_stacktrace=1"
    err_path = os.path.join(work, os.path.basename(out_dir) + ".err")
    t0 = time.monotonic()
    with open(err_path, "wb") as err, open(os.devnull, "wb") as null:
        for attempt in range(5):  # the executable may be relinked while the sweep runs
            try:
                p = subprocess.Popen(argv, stdin=subprocess.DEVNULL, stdout=null, stderr=err,
                                     preexec_fn=_limits(as_bytes), cwd=out_dir, env=env)
                break
            except OSError:
                if attempt == 4:
                    raise
                time.sleep(2)
        t0 = time.monotonic()
        timed_out = False
        delay = 0.001
        while True:
            pid, status, ru = os.wait4(p.pid, os.WNOHANG)
            if pid:
                break
            if time.monotonic() - t0 > timeout:
                timed_out = True
                try:
                    os.killpg(p.pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
                pid, status, ru = os.wait4(p.pid, 0)
                break
            time.sleep(delay)
            delay = min(delay * 2, 0.02)
        p.returncode = 0  # reaped here; keep Popen from waiting again
    seconds = time.monotonic() - t0
    with open(err_path, "rb") as f:
        stderr = f.read().decode("utf-8", "replace")
    os.remove(err_path)
    outputs = sorted(os.listdir(out_dir))
    shutil.rmtree(out_dir, ignore_errors=True)
    res = dict(job)
    res.update({
        "argv": argv,
        "rc": os.WEXITSTATUS(status) if os.WIFEXITED(status) else None,
        "signal": os.WTERMSIG(status) if os.WIFSIGNALED(status) else None,
        "timed_out": timed_out, "seconds": round(seconds, 3),
        "peak_rss": ru.ru_maxrss * 1024, "stderr": stderr, "outputs": outputs,
    })
    return res


def message_lines(stderr):
    return [ln for ln in stderr.splitlines()
            if ln.strip() and not ln.startswith("anatomesh: warning")]


def classify(r, memory_bound):
    """The failure classes of one run (empty: it passed)."""
    bad = []
    expect = r["expect"]
    if r["timed_out"]:
        return ["hang"]
    if r["signal"] is not None:
        return ["crash"]
    if r["rc"] in (86, 87):
        return ["sanitizer"]
    if r["peak_rss"] > memory_bound:
        bad.append("memory")
    lines = message_lines(r["stderr"])
    if r["rc"] == 0:
        if expect == "error":
            bad.append("silent-success")
        if r["out_name"] and r["out_name"] not in r["outputs"]:
            bad.append("missing-output")
        return bad
    if r["rc"] not in (1, 2):
        bad.append("bad-exit")
    if expect == "ok" and not r.get("refusal_allowed"):
        bad.append("valid-refused")
    if not lines:
        bad.append("no-message")
    elif len(lines) > 1:
        bad.append("multi-line")
    if lines and not any(n in ln for ln in lines for n in r["names"]):
        bad.append("no-filename")
    if r["outputs"]:
        bad.append("partial-output")
    return bad


def build_jobs(manifest, corpus, cli, mode, commands_filter, formats_filter, timeout, as_bytes, work):
    refs = {k: os.path.join(corpus, v) for k, v in manifest["refs"].items()}
    jobs = []
    rotation = collections.Counter()
    for case in manifest["cases"]:
        if formats_filter and case["format"] not in formats_filter:
            continue
        cmds = COMMANDS[case["kind"]]
        names = list(cmds)
        others = names[1:]
        if mode == "full":
            chosen = names
        else:
            # info on every case; a second command in rotation on every third refused case, and
            # on every valid control (which also goes through convert).
            key = (case["kind"], case["expect"] == "ok")
            k = rotation[key]
            rotation[key] += 1
            chosen = ["info"]
            if case["expect"] == "ok":
                chosen += ["convert"] + [n for n in [others[1:][k % (len(others) - 1)]]]
            elif k % 3 == 0:
                chosen.append(others[(k // 3) % len(others)])
        if commands_filter:
            chosen = [n for n in chosen if n in commands_filter]
        path = os.path.join(corpus, case["path"])
        file_names = {os.path.basename(os.path.join(corpus, f)) for f in case["files"]}
        file_names.add(os.path.basename(path))
        for name in chosen:
            template, out_name = cmds[name]
            argv = [cli] + [a.replace("{in}", path).replace("{ref_image}", refs["image"])
                            .replace("{ref_mesh}", refs["mesh"]) for a in template] + ["--quiet"]
            jobs.append({
                "case": case["id"], "format": case["format"], "kind": case["kind"],
                "mutation": case["mutation"], "expect": case["expect"], "command": name,
                "argv": argv, "out_name": out_name, "names": sorted(file_names),
                "refusal_allowed": name == "surface" and case["format"] in SURFACE_2D_FORMATS,
                "timeout": timeout, "as_bytes": as_bytes, "work": work,
            })
    return jobs


def summarise(results, memory_bound, max_list):
    failures = []
    by_class = collections.Counter()
    by_fmt_cmd = collections.defaultdict(collections.Counter)
    examples = collections.defaultdict(list)
    for r in results:
        cl = classify(r, memory_bound)
        r["classes"] = cl
        for c in cl:
            by_class[c] += 1
            by_fmt_cmd[(r["format"], r["command"])][c] += 1
            if len(examples[c]) < 3:
                examples[c].append(r)
        if cl:
            failures.append(r)
    n = len(results)
    print(f"sweep: {n} runs over {len({r['case'] for r in results})} cases, "
          f"{len(failures)} failing runs")
    print("\nby class:")
    for c in CLASSES:
        print(f"  {c:15s} {by_class.get(c, 0)}")
    if by_fmt_cmd:
        print("\nby format / command (failing runs per class):")
        for (f, cmd), cnt in sorted(by_fmt_cmd.items()):
            print(f"  {f:14s} {cmd:11s} " + ", ".join(f"{c} {cnt[c]}" for c in CLASSES if cnt[c]))
    peak = max((r["peak_rss"] for r in results), default=0)
    slow = max(results, key=lambda r: r["seconds"]) if results else None
    print(f"\npeak RSS of any run: {peak / 2 ** 20:.1f} MiB; slowest run: "
          f"{slow['seconds'] if slow else 0:.2f} s ({slow['case'] + ' ' + slow['command'] if slow else '-'})")
    if failures:
        print(f"\nfailures (first {max_list}):")
        for r in failures[:max_list]:
            lines = message_lines(r["stderr"])
            msg = " | ".join(lines[:3])[:300]
            detail = (f"rc={r['rc']}" if r["signal"] is None else f"signal={r['signal']}")
            if r["timed_out"]:
                detail = "timeout"
            extra = f" outputs={r['outputs']}" if r["outputs"] and r["rc"] != 0 else ""
            print(f"  [{','.join(r['classes'])}] {r['case']} {r['command']} ({r['expect']}) {detail}"
                  f" {r['peak_rss'] / 2 ** 20:.0f}MiB{extra}: {msg}")
    return failures, by_class, by_fmt_cmd


def main():
    ap = argparse.ArgumentParser(description="Malformed-input sweep of the anatomesh CLI.")
    ap.add_argument("--cli", required=True, help="the anatomesh executable")
    ap.add_argument("--corpus", required=True, help="folder holding manifest.json (make_corpus.py)")
    ap.add_argument("--generate", action="store_true",
                    help="(re)generate the corpus into --corpus first with make_corpus.py")
    ap.add_argument("--mode", choices=["ctest", "full"], default="ctest")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--timeout", type=float, default=10.0, help="seconds per run")
    ap.add_argument("--address-space-gib", type=float, default=4.0)
    ap.add_argument("--memory-bound-mib", type=float, default=1024.0, help="peak RSS allowed per run")
    ap.add_argument("--commands", help="comma-separated command names (info,convert,...)")
    ap.add_argument("--formats", help="comma-separated corpus formats (nifti1,ply_ascii,...)")
    ap.add_argument("--report", help="write every run's result to this JSON file")
    ap.add_argument("--list", type=int, default=200, help="failures to print")
    args = ap.parse_args()

    cli = os.path.abspath(args.cli)
    if not os.access(cli, os.X_OK):
        print(f"sweep: error: '{cli}' is not an executable", file=sys.stderr)
        return 2
    corpus = os.path.abspath(args.corpus)
    if args.generate:
        here = os.path.dirname(os.path.abspath(__file__))
        subprocess.run([sys.executable, os.path.join(here, "make_corpus.py"), corpus], check=True)
    try:
        with open(os.path.join(corpus, "manifest.json")) as f:
            manifest = json.load(f)
    except OSError as e:
        print(f"sweep: error: cannot read the corpus manifest: {e}", file=sys.stderr)
        return 2
    split = lambda s: set(s.split(",")) if s else None
    t0 = time.monotonic()
    work = tempfile.mkdtemp(prefix="anatomesh-sweep-")
    try:
        jobs = build_jobs(manifest, corpus, cli, args.mode, split(args.commands), split(args.formats),
                          args.timeout, int(args.address_space_gib * GIB), work)
        with ProcessPoolExecutor(max_workers=max(1, args.jobs)) as ex:
            results = list(ex.map(run_one, jobs, chunksize=8))
    finally:
        shutil.rmtree(work, ignore_errors=True)
    failures, by_class, by_fmt_cmd = summarise(results, args.memory_bound_mib * 2 ** 20, args.list)
    print(f"\nsweep: {time.monotonic() - t0:.1f} s wall, {args.jobs} workers")
    if args.report:
        with open(args.report, "w") as f:
            json.dump({"by_class": by_class, "by_format_command": {f"{k[0]} {k[1]}": v
                                                                    for k, v in by_fmt_cmd.items()},
                       "runs": [{k: v for k, v in r.items() if k not in ("work", "as_bytes")}
                                for r in results]}, f, indent=1)
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
