#!/usr/bin/env python3
"""Soak of cohort's process engine: does anything grow over an hour?

Two parts, by default at the same time:

* realtime: one `cohort run sim2-novel-64 --mode realtime` lasting the whole soak
  (`--duration` is simulated seconds; at the default speed 1 that is wall seconds);
* lockstep: `cohort run sim2-novel` (lockstep) run back to back until the soak's time
  is up.

Every ~10 s it samples the memory (VmRSS, VmHWM, RssAnon, RssShmem) and open fds of the
launcher and of every process below it, found from the launcher's pid through
/proc/PID/task/TID/children (never by name, so other users' and other soaks' processes are
never counted), into <out>/rss.csv. The lockstep part also samples each run every 0.25 s
to catch the peak (VmHWM) of processes living a second or two. At the end it compares RSS
after the first minute with RSS at the end per process kind, reads the realtime run's
latency.json (deadline misses of each loop next to the `host (bare)` row), summarises the
lockstep runs (ticks/s, peak RSS of the first and last runs, failures), counts the files
in /dev/shm and in the per-user iceoryx2 root before and after, prints an aligned table
and writes <out>/summary.json and <out>/summary.csv.

Usage:
  scripts/soak.py --out soak/2026-12-23 [--minutes 60] [--bin-dir target/release]

Python 3 standard library only. Linux only (/proc).
"""

from __future__ import annotations

import argparse
import csv
import datetime as dt
import json
import os
import re
import statistics
import subprocess
import sys
import threading
import time
from pathlib import Path

# Below this growth (MB) between the first minute and the end a process kind counts as
# flat: page-cache and allocator noise move RSS by a few hundred kB.
FLAT_MB = 3.0


def utc_now() -> str:
    return dt.datetime.now(dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")


def read_text(path: str) -> str | None:
    try:
        with open(path, encoding="utf-8", errors="replace") as f:
            return f.read()
    except OSError:
        return None


def descendants(pid: int) -> list[int]:
    """Every process below `pid`, through the kernel's children lists (no name matching)."""
    found: list[int] = []
    todo = [pid]
    while todo:
        p = todo.pop()
        try:
            tids = os.listdir(f"/proc/{p}/task")
        except OSError:
            continue
        for tid in tids:
            text = read_text(f"/proc/{p}/task/{tid}/children") or ""
            for c in text.split():
                c = int(c)
                if c not in found:
                    found.append(c)
                    todo.append(c)
    return found


def count_fds(pid: int) -> int | None:
    try:
        return len(os.listdir(f"/proc/{pid}/fd"))
    except OSError:
        return None


def role_of(pid: int) -> tuple[str, str] | None:
    """(kind, role) of a process: kind is its executable's name, role adds the vehicle."""
    raw = read_text(f"/proc/{pid}/cmdline")
    if not raw:
        return None
    argv = [a for a in raw.split("\0") if a]
    if not argv:
        return None
    kind = os.path.basename(argv[0])
    role = kind.removeprefix("cohort-") if kind.startswith("cohort-") else kind
    if "--vehicle" in argv:
        i = argv.index("--vehicle")
        if i + 1 < len(argv):
            role = f"{role}-{argv[i + 1]}"
    return kind, role


def memory_kb(pid: int) -> dict[str, int] | None:
    text = read_text(f"/proc/{pid}/status")
    if text is None:
        return None
    out = {}
    for key in ("VmRSS", "VmHWM", "RssAnon", "RssFile", "RssShmem", "Threads"):
        m = re.search(rf"^{key}:\s+(\d+)", text, re.M)
        out[key] = int(m.group(1)) if m else 0
    return out


def cpu_seconds(pid: int) -> float | None:
    """User + system CPU time of a process so far."""
    text = read_text(f"/proc/{pid}/stat")
    if not text:
        return None
    fields = text[text.rindex(")") + 2:].split()
    return round((int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK"), 2)


def iox_root() -> Path:
    """The iceoryx2 root cohort uses (ipc/src/domain.rs `iceoryx2_root`)."""
    env = os.environ.get("COHORT_IOX2_ROOT")
    if env:
        return Path(env)
    return Path(f"/tmp/cohort-{os.getuid()}/iceoryx2")


def count_tree(path: Path) -> int:
    n = 0
    for _root, dirs, files in os.walk(path):
        n += len(dirs) + len(files)
    return n


def shm_counts(run_ids: list[str] | None = None) -> dict:
    try:
        names = os.listdir("/dev/shm")
    except OSError:
        names = []
    out = {
        "dev_shm_files": len(names),
        "dev_shm_cohort_files": sum(1 for n in names if n.startswith("cohort_")),
        "iox_root": str(iox_root()),
        "iox_root_entries": count_tree(iox_root()),
    }
    if run_ids is not None:
        out["dev_shm_files_of_these_runs"] = sum(
            1 for n in names if any(n.startswith(f"cohort_{r}") for r in run_ids)
        )
    return out


def exited(pid: int) -> bool:
    """Has `pid` (our child) exited? Leaves it unreaped so its rusage can still be read."""
    try:
        info = os.waitid(os.P_PID, pid, os.WEXITED | os.WNOHANG | os.WNOWAIT)
    except ChildProcessError:
        return True
    return info is not None


def reap(pid: int) -> tuple[int, int]:
    """(exit code, max RSS in kB of the launcher and every process it reaped)."""
    _, status, usage = os.wait4(pid, 0)
    return os.waitstatus_to_exitcode(status), usage.ru_maxrss


class Sampler:
    """Writes rows of rss.csv from several threads."""

    FIELDS = [
        "utc", "t_s", "part", "run", "pid", "kind", "role", "rss_kb", "hwm_kb",
        "anon_kb", "file_kb", "shmem_kb", "threads", "fds", "cpu_s",
    ]

    def __init__(self, path: Path, t0: float):
        self.lock = threading.Lock()
        self.f = open(path, "w", newline="")
        self.w = csv.DictWriter(self.f, fieldnames=self.FIELDS)
        self.w.writeheader()
        self.t0 = t0

    def snapshot(self, launcher: int) -> list[dict]:
        rows = []
        for pid in [launcher] + descendants(launcher):
            who = role_of(pid)
            mem = memory_kb(pid)
            if who is None or mem is None:
                continue
            kind, role = who
            if pid == launcher:
                kind, role = "cohort (launcher)", "launcher"
            rows.append({
                "pid": pid, "kind": kind, "role": role, "rss_kb": mem["VmRSS"],
                "hwm_kb": mem["VmHWM"], "anon_kb": mem["RssAnon"],
                "file_kb": mem["RssFile"], "shmem_kb": mem["RssShmem"],
                "threads": mem["Threads"], "fds": count_fds(pid), "cpu_s": cpu_seconds(pid),
            })
        return rows

    def write(self, part: str, run: int, rows: list[dict]) -> None:
        now = time.monotonic() - self.t0
        with self.lock:
            for r in rows:
                self.w.writerow({"utc": utc_now(), "t_s": round(now, 1), "part": part,
                                 "run": run, **r})
            self.f.flush()

    def close(self) -> None:
        self.f.close()


def nice_prefix(level: int) -> list[str]:
    return ["nice", "-n", str(level)] if level else []


def run_realtime(args, out: Path, sampler: Sampler, stamp: str, result: dict,
                 stop_at: float) -> None:
    """The realtime part; if its scenario never starts, the fallback fills the time left."""
    realtime_once(args, out, sampler, stamp, result, args.realtime_scenario,
                  int(args.minutes * 60), "run")
    left = int(stop_at - time.monotonic())
    if (result.get("ticks_run") or 0) == 0 and args.realtime_fallback and left > 60:
        failed = dict(result)
        result.clear()
        result["failed_start"] = failed
        realtime_once(args, out, sampler, stamp + "f", result, args.realtime_fallback, left,
                      "fallback")


def realtime_once(args, out: Path, sampler: Sampler, stamp: str, result: dict,
                  scenario: str, seconds: int, name: str) -> None:
    run_id = f"soakrt{stamp}"
    folder = out / "realtime" / name
    folder.parent.mkdir(parents=True, exist_ok=True)
    cmd = nice_prefix(args.realtime_nice) + [
        str(args.bin_dir / "cohort"), "run", scenario, "--mode", "realtime",
        "--duration", str(seconds), "--out", str(folder), "--run-id", run_id,
        "--record-every", str(args.record_every), "--start-timeout", str(args.start_timeout),
        "--quiet",
    ]
    result["command"] = " ".join(cmd)
    result["run_id"] = run_id
    result["scenario"] = scenario
    log = open(out / "realtime" / f"{name}.log", "w")
    start = time.monotonic()
    proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
    result["launcher_pid"] = proc.pid
    samples: list[tuple[float, list[dict]]] = []
    # Seconds from the launcher's start to the run's: before it the launcher computes the
    # emulated band (an in-process run of the whole duration) and the processes start.
    started = None
    while not exited(proc.pid):
        rows = sampler.snapshot(proc.pid)
        if started is None and run_started(folder):
            started = time.monotonic() - start
        if rows:
            samples.append((time.monotonic() - start, rows))
            sampler.write("realtime", 0, rows)
        deadline = time.monotonic() + args.interval
        while time.monotonic() < deadline and not exited(proc.pid):
            time.sleep(0.2)
    code, maxrss = reap(proc.pid)
    proc.returncode = code
    log.close()
    result["exit_code"] = code
    result["wall_s"] = round(time.monotonic() - start, 1)
    result["tree_max_rss_kb"] = maxrss
    result["started_after_s"] = round(started, 1) if started is not None else None
    result["rss"] = first_minute_vs_end(samples, started or 0.0)
    launcher_fds = [
        (t, r["fds"]) for t, rows in samples for r in rows if r["role"] == "launcher"
    ]
    result["launcher_fds"] = {
        "first": launcher_fds[0][1] if launcher_fds else None,
        "after_first_minute": next(
            (f for t, f in launcher_fds if t >= (started or 0.0) + 60), None),
        "end": launcher_fds[-1][1] if launcher_fds else None,
    }
    result["shm_of_run_after"] = shm_counts([run_id])["dev_shm_files_of_these_runs"]
    result["latency"] = read_latency(folder)
    summary = read_json(folder / "summary.json") or {}
    rt = summary.get("realtime") or {}
    result["outcome"] = summary.get("outcome")
    result["bound_met"] = summary.get("bound_met")
    result["host_stalls"] = len(rt.get("host_stalls") or [])
    result["ticks_run"] = summary.get("ticks_run")


def run_started(folder: Path) -> bool:
    """Has the realtime run begun its first tick (the plant logs that it started)?"""
    return "started role=plant" in (read_text(str(folder / "logs" / "plant.log")) or "")


def first_minute_vs_end(samples: list[tuple[float, list[dict]]], started: float) -> dict:
    """Per process kind: RSS a minute into the run and at the last sample."""
    if not samples:
        return {}
    # Compare samples holding every process of the run: before the start and during the
    # teardown some are missing.
    most = max(len(rows) for _, rows in samples)
    full = [(t, rows) for t, rows in samples if len(rows) == most]
    first_t, first = next(((t, rows) for t, rows in full if t >= started + 60), full[0])
    last_t, last = full[-1]
    by_role_first = {r["role"]: r for r in first}
    by_role_last = {r["role"]: r for r in last}
    kinds: dict[str, dict] = {}
    for role, a in by_role_first.items():
        b = by_role_last.get(role)
        if b is None:
            continue
        k = kinds.setdefault(a["kind"], {"n": 0, "first_kb": [], "end_kb": [], "growth_kb": [],
                                         "anon_growth_kb": [], "fds_growth": []})
        k["n"] += 1
        k["first_kb"].append(a["rss_kb"])
        k["end_kb"].append(b["rss_kb"])
        k["growth_kb"].append(b["rss_kb"] - a["rss_kb"])
        k["anon_growth_kb"].append(b["anon_kb"] - a["anon_kb"])
        k["fds_growth"].append((b["fds"] or 0) - (a["fds"] or 0))
    out = {"started_t_s": round(started, 1), "first_t_s": round(first_t, 1),
           "end_t_s": round(last_t, 1), "kinds": {}}
    for kind, k in sorted(kinds.items()):
        out["kinds"][kind] = {
            "n": k["n"],
            "first_mb_max": round(max(k["first_kb"]) / 1024, 1),
            "end_mb_max": round(max(k["end_kb"]) / 1024, 1),
            "growth_mb_max": round(max(k["growth_kb"]) / 1024, 2),
            "growth_mb_min": round(min(k["growth_kb"]) / 1024, 2),
            "anon_growth_mb_max": round(max(k["anon_growth_kb"]) / 1024, 2),
            "fds_growth_max": max(k["fds_growth"]),
            "flat": max(abs(g) for g in k["growth_kb"]) / 1024 <= FLAT_MB,
        }
    return out


def read_json(path: Path):
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def read_latency(folder: Path) -> dict:
    """Deadline misses etc. of each loop and the host's bare loop, from latency.json."""
    lat = read_json(folder / "latency.json")
    if not lat:
        return {}
    rows = {}

    def row(d: dict) -> dict:
        j = d.get("jitter") or {}
        return {"rate_hz": d.get("rate_hz"), "loops": d.get("loops"),
                "misses": d.get("deadline_misses"), "p99_us": j.get("p99_us"),
                "p999_us": j.get("p999_us"), "max_us": j.get("max_us"),
                "longest_stall_us": d.get("longest_stall_us")}

    if lat.get("host"):
        rows["host (bare)"] = row(lat["host"])
    procs = lat.get("processes") or {}
    agents = [row(v) for k, v in procs.items() if k.startswith("agent-")]
    for name, v in sorted(procs.items()):
        if not name.startswith("agent-"):
            rows[name] = row(v)
    if agents:
        rows[f"agent-* ({len(agents)}, max / sum of misses)"] = {
            "rate_hz": agents[0]["rate_hz"],
            "loops": max(a["loops"] or 0 for a in agents),
            "misses": sum(a["misses"] or 0 for a in agents),
            "misses_max_one_agent": max(a["misses"] or 0 for a in agents),
            "p99_us": max(a["p99_us"] or 0 for a in agents),
            "p999_us": max(a["p999_us"] or 0 for a in agents),
            "max_us": max(a["max_us"] or 0 for a in agents),
            "longest_stall_us": max(a["longest_stall_us"] or 0 for a in agents),
        }
    return {"loops": rows, "end_to_end": lat.get("end_to_end"),
            "missing": lat.get("missing")}


def run_lockstep(args, out: Path, sampler: Sampler, stamp: str, result: dict,
                 stop_at: float) -> None:
    base = out / "lockstep"
    base.mkdir(parents=True, exist_ok=True)
    runs: list[dict] = []
    result["runs"] = runs
    result["command"] = " ".join(nice_prefix(args.lockstep_nice) + [
        str(args.bin_dir / "cohort"), "run", args.lockstep_scenario, "--out",
        str(base / "run-N"), "--run-id", f"soakls{stamp}nN", "--quiet"])
    n = 0
    t0 = time.monotonic()
    next_csv = t0
    while time.monotonic() < stop_at:
        n += 1
        run_id = f"soakls{stamp}n{n}"
        folder = base / f"run-{n}"
        cmd = nice_prefix(args.lockstep_nice) + [
            str(args.bin_dir / "cohort"), "run", args.lockstep_scenario, "--out", str(folder),
            "--run-id", run_id, "--quiet",
        ]
        log_path = base / f"run-{n}.log"
        log = open(log_path, "w")
        start = time.monotonic()
        proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT,
                                start_new_session=True)
        peak: dict[str, int] = {}  # role -> last VmHWM seen
        kind_of: dict[str, str] = {}
        launcher_fds = None
        while not exited(proc.pid):
            rows = sampler.snapshot(proc.pid)
            for r in rows:
                peak[r["role"]] = max(peak.get(r["role"], 0), r["hwm_kb"])
                kind_of[r["role"]] = r["kind"]
                if r["role"] == "launcher" and len(rows) > 1:
                    # The launcher's fds while its children run, the most it holds.
                    launcher_fds = max(launcher_fds or 0, r["fds"] or 0)
            if rows and time.monotonic() >= next_csv:
                sampler.write("lockstep", n, rows)
                next_csv = time.monotonic() + args.interval
            time.sleep(0.25)
        code, maxrss = reap(proc.pid)
        proc.returncode = code
        log.close()
        summary = read_json(folder / "summary.json") or {}
        kinds: dict[str, int] = {}
        for role, kb in peak.items():
            k = kind_of[role]
            kinds[k] = max(kinds.get(k, 0), kb)
        ok = code == 0 and summary.get("outcome") == "completed"
        runs.append({
            "run": n, "t_s": round(start - t0, 1), "exit_code": code,
            "outcome": summary.get("outcome"),
            "ticks_per_second": summary.get("ticks_per_second"),
            "wall_s": round(time.monotonic() - start, 2),
            "tree_max_rss_kb": maxrss, "peak_hwm_kb": kinds,
            "launcher_fds": launcher_fds,
            "shm_left": shm_counts([run_id])["dev_shm_files_of_these_runs"],
            "ok": ok,
        })
        # Keep the first run, the failures and (below) the last; a run's trajectory is
        # ~24 MB and an hour is ~1000 runs.
        if ok and n > 1 and not args.keep_runs:
            prev = base / f"run-{n - 1}"
            if n - 1 > 1 and runs[-2]["ok"]:
                remove_tree(prev)
                (base / f"run-{n - 1}.log").unlink(missing_ok=True)
    result["lockstep_summary"] = summarise_runs(runs)


def remove_tree(path: Path) -> None:
    for root, dirs, files in os.walk(path, topdown=False):
        for f in files:
            os.unlink(os.path.join(root, f))
        for d in dirs:
            os.rmdir(os.path.join(root, d))
    if path.exists():
        path.rmdir()


def summarise_runs(runs: list[dict]) -> dict:
    if not runs:
        return {}
    tps = [r["ticks_per_second"] for r in runs if r["ticks_per_second"]]
    first, last = runs[0], runs[-1]
    # First minute vs the end: the largest peak of each kind over the runs that started in
    # the first minute, against the runs of the last minute.
    end_t = last["t_s"]
    early = [r for r in runs if r["t_s"] < 60] or [first]
    late = [r for r in runs if r["t_s"] >= end_t - 60] or [last]
    kinds = sorted({k for r in runs for k in r["peak_hwm_kb"]})

    def peak(rs, k):
        v = [r["peak_hwm_kb"].get(k, 0) for r in rs if r["peak_hwm_kb"].get(k)]
        return max(v) if v else None

    per_kind = {}
    for k in kinds:
        a, b = peak(early, k), peak(late, k)
        allv = [r["peak_hwm_kb"][k] for r in runs if k in r["peak_hwm_kb"]]
        per_kind[k] = {
            "first_minute_mb": round(a / 1024, 1) if a else None,
            "last_minute_mb": round(b / 1024, 1) if b else None,
            "growth_mb": round((b - a) / 1024, 2) if a and b else None,
            "min_mb": round(min(allv) / 1024, 1), "max_mb": round(max(allv) / 1024, 1),
            "flat": a is not None and b is not None and abs(b - a) / 1024 <= FLAT_MB,
        }
    lfds = [r["launcher_fds"] for r in runs if r["launcher_fds"] is not None]
    return {
        "runs": len(runs),
        "failures": sum(1 for r in runs if not r["ok"]),
        "failed_runs": [r["run"] for r in runs if not r["ok"]],
        "ticks_per_second": {
            "first": first["ticks_per_second"], "last": last["ticks_per_second"],
            "min": min(tps) if tps else None, "median": statistics.median(tps) if tps else None,
            "max": max(tps) if tps else None,
            "first_minute_median": statistics.median(
                [r["ticks_per_second"] for r in early if r["ticks_per_second"]] or [0]),
            "last_minute_median": statistics.median(
                [r["ticks_per_second"] for r in late if r["ticks_per_second"]] or [0]),
        },
        "tree_max_rss_mb": {"first": round(first["tree_max_rss_kb"] / 1024, 1),
                            "last": round(last["tree_max_rss_kb"] / 1024, 1),
                            "max": round(max(r["tree_max_rss_kb"] for r in runs) / 1024, 1)},
        "peak_rss_per_kind": per_kind,
        "launcher_fds": {"first": lfds[0] if lfds else None, "last": lfds[-1] if lfds else None,
                         "max": max(lfds) if lfds else None},
        "shm_left_by_runs": sum(r["shm_left"] for r in runs),
    }


def table(rows: list[list], head: list[str]) -> str:
    cells = [head] + [["" if c is None else str(c) for c in r] for r in rows]
    widths = [max(len(r[i]) for r in cells) for i in range(len(head))]
    lines = []
    for j, r in enumerate(cells):
        lines.append("  ".join(c.ljust(widths[i]) if i == 0 else c.rjust(widths[i])
                               for i, c in enumerate(r)))
        if j == 0:
            lines.append("  ".join("-" * w for w in widths))
    return "\n".join(lines)


def report(summary: dict) -> tuple[str, list[list]]:
    """The printed tables, and the rows of summary.csv (section, name, figures...)."""
    out = []
    csv_rows: list[list] = []
    rt = summary.get("realtime")
    if rt and rt.get("failed_start"):
        f = rt["failed_start"]
        out.append(f"== realtime: NEVER STARTED: {f.get('command')}: exit {f.get('exit_code')}, "
                   f"{f.get('outcome')}, after {f.get('wall_s')} s; ran the fallback instead")
        csv_rows.append(["realtime_failed_start", f.get("scenario"), f.get("exit_code"),
                         f.get("wall_s"), f.get("outcome")])
    if rt:
        out.append(f"== realtime: {rt.get('command')}")
        out.append(f"exit {rt.get('exit_code')}, outcome {rt.get('outcome')}, bound met "
                   f"{rt.get('bound_met')}, host stalls {rt.get('host_stalls')}, "
                   f"wall {rt.get('wall_s')} s, ticks {rt.get('ticks_run')}")
        rss = rt.get("rss", {})
        rows = []
        for kind, k in rss.get("kinds", {}).items():
            rows.append([kind, k["n"], k["first_mb_max"], k["end_mb_max"],
                         f"{k['growth_mb_min']}..{k['growth_mb_max']}",
                         k["anon_growth_mb_max"], k["fds_growth_max"],
                         "yes" if k["flat"] else "NO"])
            csv_rows.append(["realtime_rss", kind, k["n"], k["first_mb_max"], k["end_mb_max"],
                             k["growth_mb_min"], k["growth_mb_max"], k["flat"]])
        out.append(f"run started {rss.get('started_t_s')} s after the launcher; RSS at "
                   f"{rss.get('first_t_s')} s vs at {rss.get('end_t_s')} s "
                   "(max over the processes of a kind):")
        out.append(table(rows, ["process", "n", "1 min MB", "end MB", "growth MB",
                                "anon growth MB", "fds growth", "flat"]))
        rows = []
        for name, r in rt.get("latency", {}).get("loops", {}).items():
            rows.append([name, r["rate_hz"], r["loops"], r["misses"], r["p99_us"],
                         r["p999_us"], r["max_us"], r["longest_stall_us"]])
            csv_rows.append(["realtime_loop", name, r["rate_hz"], r["loops"], r["misses"],
                             r["p99_us"], r["p999_us"], r["max_us"], r["longest_stall_us"]])
        out.append("Deadline misses per loop (latency.json):")
        out.append(table(rows, ["loop", "Hz", "loops", "misses", "p99 us", "p99.9 us",
                                "max us", "longest stall us"]))
        f = rt.get("launcher_fds", {})
        out.append(f"launcher fds: first {f.get('first')}, after 1 min "
                   f"{f.get('after_first_minute')}, end {f.get('end')}; shm files of the run "
                   f"left after it: {rt.get('shm_of_run_after')}")
        csv_rows.append(["realtime_launcher_fds", "launcher", f.get("first"),
                         f.get("after_first_minute"), f.get("end")])
    ls = summary.get("lockstep")
    if ls and ls.get("lockstep_summary"):
        s = ls["lockstep_summary"]
        t = s["ticks_per_second"]
        out.append(f"== lockstep: {ls.get('command')}")
        out.append(f"runs {s['runs']}, failures {s['failures']} {s['failed_runs'] or ''}")
        out.append(table([[
            "ticks/s", fmt(t["first"]), fmt(t["last"]), fmt(t["min"]), fmt(t["median"]),
            fmt(t["max"]), fmt(t["first_minute_median"]), fmt(t["last_minute_median"])]],
            ["", "first", "last", "min", "median", "max", "1st-min median",
             "last-min median"]))
        csv_rows.append(["lockstep_ticks_per_second", "all", t["first"], t["last"], t["min"],
                         t["median"], t["max"], t["first_minute_median"],
                         t["last_minute_median"]])
        rows = []
        for kind, k in s["peak_rss_per_kind"].items():
            rows.append([kind, k["first_minute_mb"], k["last_minute_mb"], k["growth_mb"],
                         k["min_mb"], k["max_mb"], "yes" if k["flat"] else "NO"])
            csv_rows.append(["lockstep_peak_rss", kind, k["first_minute_mb"],
                             k["last_minute_mb"], k["growth_mb"], k["min_mb"], k["max_mb"],
                             k["flat"]])
        out.append("Peak RSS (VmHWM) per process kind, runs of the first minute vs the last:")
        out.append(table(rows, ["process", "1st min MB", "last min MB", "growth MB",
                                "min MB", "max MB", "flat"]))
        f = s["launcher_fds"]
        out.append(f"whole tree max RSS (wait4): first run {s['tree_max_rss_mb']['first']} MB, "
                   f"last {s['tree_max_rss_mb']['last']} MB, max {s['tree_max_rss_mb']['max']}"
                   f" MB; launcher fds first {f['first']}, last {f['last']}, max {f['max']}; "
                   f"shm files left by the runs: {s['shm_left_by_runs']}")
        csv_rows.append(["lockstep_launcher_fds", "launcher", f["first"], f["last"], f["max"]])
    b, a = summary.get("shm_before", {}), summary.get("shm_after", {})
    out.append("== /dev/shm and the iceoryx2 root (whole machine, other users' runs included)")
    rows = []
    for key in ("dev_shm_files", "dev_shm_cohort_files", "iox_root_entries",
                "dev_shm_files_of_these_runs"):
        rows.append([key, b.get(key), a.get(key)])
        csv_rows.append(["shm", key, b.get(key), a.get(key)])
    out.append(table(rows, ["", "before", "after"]))
    return "\n".join(out), csv_rows


def fmt(x) -> str:
    return "" if x is None else f"{x:.0f}"


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--minutes", type=float, default=60, help="length of the soak [60]")
    p.add_argument("--bin-dir", type=Path, default=Path("target/release"),
                   help="folder holding cohort and cohort-* [target/release]")
    p.add_argument("--out", type=Path, required=True, help="output folder (must not exist)")
    p.add_argument("--parts", default="realtime,lockstep",
                   help="which parts, run at the same time [realtime,lockstep]")
    p.add_argument("--interval", type=float, default=10, help="seconds between samples [10]")
    p.add_argument("--realtime-scenario", default="sim2-novel-64")
    p.add_argument("--realtime-fallback", default="sim2-novel",
                   help="(realtime) scenario run for the time left if the first never starts "
                        "('' for none) [sim2-novel]")
    p.add_argument("--lockstep-scenario", default="sim2-novel")
    p.add_argument("--record-every", type=int, default=100,
                   help="(realtime) record every N-th tick: an hour of 64 vehicles at every "
                        "tick is ~50 GB of CSV [100]")
    p.add_argument("--start-timeout", type=float, default=120,
                   help="(realtime) seconds for the 66 processes of sim2-novel-64 to be ready: "
                        "on a loaded 2-core machine 30 is not enough [120]")
    p.add_argument("--realtime-nice", type=int, default=0,
                   help="nice level of the realtime run (its loops are SCHED_FIFO anyway) [0]")
    p.add_argument("--lockstep-nice", type=int, default=19,
                   help="nice level of the lockstep runs, so they leave the CPU to others [19]")
    p.add_argument("--keep-runs", action="store_true",
                   help="keep every lockstep run folder (default: first, last, failures)")
    args = p.parse_args()

    parts = [x.strip() for x in args.parts.split(",") if x.strip()]
    if not set(parts) <= {"realtime", "lockstep"} or not parts:
        p.error("--parts takes realtime, lockstep or both")
    cohort = args.bin_dir / "cohort"
    if not os.access(cohort, os.X_OK):
        p.error(f"{cohort} is not an executable")
    args.bin_dir = args.bin_dir.resolve()
    if args.out.exists():
        p.error(f"{args.out} exists: give each soak its own folder")
    args.out.mkdir(parents=True)
    out = args.out.resolve()

    stamp = dt.datetime.now(dt.timezone.utc).strftime("%Y%m%d%H%M%S")
    t0 = time.monotonic()
    sampler = Sampler(out / "rss.csv", t0)
    summary: dict = {"started": utc_now(), "minutes": args.minutes,
                     "bin_dir": str(args.bin_dir), "parts": parts,
                     "host": os.uname().nodename, "cpus": os.cpu_count(),
                     "loadavg_before": os.getloadavg(), "shm_before": shm_counts([])}
    stop_at = t0 + args.minutes * 60
    threads = []
    if "realtime" in parts:
        summary["realtime"] = {}
        threads.append(threading.Thread(
            target=run_realtime,
            args=(args, out, sampler, stamp, summary["realtime"], stop_at)))
    if "lockstep" in parts:
        summary["lockstep"] = {}
        threads.append(threading.Thread(
            target=run_lockstep,
            args=(args, out, sampler, stamp, summary["lockstep"], stop_at)))
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    sampler.close()
    ids = []
    if "realtime" in parts:
        ids.append(summary["realtime"].get("run_id", ""))
        ids.append((summary["realtime"].get("failed_start") or {}).get("run_id", ""))
    if "lockstep" in parts:
        ids.append(f"soakls{stamp}n")
    summary["shm_after"] = shm_counts([i for i in ids if i])
    summary["shm_before"]["dev_shm_files_of_these_runs"] = 0
    summary["finished"] = utc_now()
    summary["loadavg_after"] = os.getloadavg()
    text, csv_rows = report(summary)
    (out / "summary.json").write_text(json.dumps(summary, indent=1))
    with open(out / "summary.csv", "w", newline="") as f:
        csv.writer(f).writerows([["section", "name", "figures..."]] + csv_rows)
    if "lockstep" in parts:
        with open(out / "lockstep" / "runs.csv", "w", newline="") as f:
            w = csv.writer(f)
            kinds = sorted({k for r in summary["lockstep"]["runs"] for k in r["peak_hwm_kb"]})
            w.writerow(["run", "t_s", "exit_code", "outcome", "ticks_per_second", "wall_s",
                        "tree_max_rss_kb", "launcher_fds", "shm_left"]
                       + [f"peak_kb {k}" for k in kinds])
            for r in summary["lockstep"]["runs"]:
                w.writerow([r["run"], r["t_s"], r["exit_code"], r["outcome"],
                            r["ticks_per_second"], r["wall_s"], r["tree_max_rss_kb"],
                            r["launcher_fds"], r["shm_left"]]
                           + [r["peak_hwm_kb"].get(k) for k in kinds])
    print(text)
    print(f"\nwritten: {out}/summary.json, summary.csv, rss.csv")
    failed = (summary.get("realtime", {}).get("exit_code") not in (None, 0)
              or (summary.get("lockstep", {}).get("lockstep_summary") or {}).get("failures"))
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
