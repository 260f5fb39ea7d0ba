"""Fault scenarios on the testbed (deploy/testbed/testbed.py); each ends with an archive check.

    0 baseline   one run over REST and one by `ray job submit`, undisturbed (the reference archive)
    1 longcut    a training worker's link cut for longer than Ray's node-death timeout, then restored
    2 shortcut   the same for a few seconds only
    3 hostkill   a training worker host killed outright (every process), then a new worker host joins
    4 flap       a training worker's link down/up every few seconds
    5 coordkill  the coordinator SIGKILLed while both workers train, then restarted
    6 headkill   the whole head host killed (GCS gone) while a REST run and a job run train, restarted

Every check: status completed, real eval ids exactly 0..N-1 once each, all ``ok``, budget exact,
``aiea verify`` (every a* replays to its reward), and, for the same config and seed, the same
archive content as the baseline (all columns a deterministic algorithm fixes; not timings,
workers, node or task ids).
"""

from __future__ import annotations

import subprocess
import threading
import time
from pathlib import Path

from testbed import VENV_BIN, Testbed

CONFIG = {"task": "Walker-v0", "algorithm": "aiea", "seed": 7, "pop_size": 4, "max_evals": 8, "ppo_updates": 4,
          "ppo_steps": 64, "eval_every": 4}


def job_flags(cfg: dict | None = None) -> list[str]:
    """The same run as ``cfg`` (default CONFIG) as `aiea run` flags, for `ray job submit`."""
    cfg = cfg or CONFIG
    out = []
    for k, v in cfg.items():
        out += [f"--{k.replace('_', '-')}", str(v)]
    return out + ["--pool-size", "1", "--quiet"]


# What the algorithm determines (for one seed); everything else is when/where it ran.
COMPARED = ("eval_id", "candidate_id", "generation", "kind", "origin", "parent_eval_id", "parent2_eval_id", "body",
            "body_hash", "matched_eval_id", "match_distance", "inherited_columns", "filled_columns",
            "surrogate_reward", "error_estimate", "score", "selected", "real_reward", "status", "actions", "seed",
            "ppo_timesteps", "ppo_env_steps")
RUN_TIMEOUT = 600


# ------------------------------------------------------------------------------------------ watching a run
class Watch:
    """Polls the run over REST (root namespace) once a second: status, evals, errors, when each eval landed."""

    def __init__(self, tb: Testbed, run_id: str):
        self.tb, self.run_id = tb, run_id
        self.samples: list[tuple[float, str | None, int | None, str | None]] = []  # (t, status, evals, error)
        self.stop = threading.Event()
        self.t0 = time.monotonic()
        self.th = threading.Thread(target=self._loop, daemon=True)
        self.th.start()

    def _loop(self):
        while not self.stop.is_set():
            r = self.tb.get(f"/runs/{self.run_id}", timeout=3)
            t = time.monotonic()
            if r is None:
                self.samples.append((t, "unreachable", None, None))
            else:
                self.samples.append((t, r.get("status"), r.get("evals_used"), r.get("error")))
            self.stop.wait(1.0)

    def evals(self) -> int:
        return max([s[2] for s in self.samples if s[2] is not None] or [0])

    def status(self) -> str | None:
        return self.samples[-1][1] if self.samples else None

    def wait_done(self, timeout: float = RUN_TIMEOUT) -> str | None:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if self.status() in ("completed", "failed", "cancelled"):
                break
            time.sleep(1)
        self.stop.set()
        self.th.join(5)
        return self.status()

    def landed(self) -> list[float]:
        """Times at which the stored evaluation count went up."""
        out, last = [], 0
        for t, _, n, _ in self.samples:
            if n is not None and n > last:
                out.append(t)
                last = n
        return out

    def during(self, a: float, b: float) -> dict:
        """What REST showed between a and b: the statuses, errors and evals seen."""
        seen = [s for s in self.samples if a <= s[0] <= b]
        return {"statuses": sorted({s[1] for s in seen if s[1]}),
                "errors": sorted({s[3][:120] for s in seen if s[3]}),
                "evals": sorted({s[2] for s in seen if s[2] is not None})}

    def go_on_after(self, t_end: float) -> float | None:
        """Seconds from ``t_end`` (the fault's end) to the next stored evaluation; 0 if the run
        finished before it (nothing was left to wait for)."""
        after = [t for t in self.landed() if t > t_end]
        if after:
            return round(after[0] - t_end, 1)
        return 0.0 if self.status() == "completed" else None

    def longest_gap(self) -> float:
        ts = [self.t0, *self.landed()]
        return round(max(b - a for a, b in zip(ts, ts[1:])) if len(ts) > 1 else 0.0, 1)


# ------------------------------------------------------------------------------------------ archive checks
def real_rows(tb: Testbed, run_id: str) -> list[dict]:
    import pyarrow.dataset as ds

    rows = ds.dataset(tb.archive / run_id / "evaluations").to_table().to_pylist()
    return rows


def archive_check(tb: Testbed, run_id: str, budget: int) -> dict:
    import json

    rows = real_rows(tb, run_id)
    real = sorted((r for r in rows if r["kind"] == "real"), key=lambda r: r["eval_id"])
    ids = [r["eval_id"] for r in real]
    man = json.loads((tb.archive / run_id / "manifest.json").read_text())
    v = subprocess.run([str(VENV_BIN / "aiea"), "verify", run_id, "--archive", str(tb.archive)], capture_output=True,
                       text=True, timeout=600, env=tb.client_env())
    out = {"status": man.get("status"), "real_rows": len(real), "exactly_once": ids == list(range(budget)),
           "all_ok": all(r["status"] == "ok" for r in real), "budget_exact": len(real) == budget,
           "verify_rc": v.returncode, "rows_lost": max(0, budget - len(set(ids))),
           "duplicates": len(ids) - len(set(ids)), "hosts": sorted({(r["worker"] or "?").split(":")[0] for r in real})}
    if v.returncode:
        out["verify_tail"] = (v.stdout + v.stderr)[-400:]
    out["ok"] = bool(out["status"] == "completed" and out["exactly_once"] and out["all_ok"] and v.returncode == 0)
    return out


def canonical(tb: Testbed, run_id: str) -> list[tuple]:
    """The run's rows reduced to what the algorithm determines, in a fixed order."""
    import numpy as np

    out = []
    for r in real_rows(tb, run_id):
        vals = []
        for c in COMPARED:
            v = r.get(c)
            if isinstance(v, list):
                v = repr(np.asarray(v, dtype=object).tolist())
            vals.append(v)
        out.append(tuple(vals))
    key = (COMPARED.index("kind"), COMPARED.index("candidate_id"), COMPARED.index("generation"))
    return sorted(out, key=lambda t: tuple(str(t[i]) for i in key))


def compare(tb: Testbed, run_id: str, base_id: str | None) -> dict:
    if not base_id:
        return {"same_as_baseline": None}
    a, b = canonical(tb, run_id), canonical(tb, base_id)
    diff = [i for i, (x, y) in enumerate(zip(a, b)) if x != y]
    cols = sorted({COMPARED[j] for i in diff for j, (p, q) in enumerate(zip(a[i], b[i])) if p != q})
    return {"same_as_baseline": len(a) == len(b) and not diff, "rows": len(a), "baseline_rows": len(b),
            "differing_rows": len(diff) + abs(len(a) - len(b)), "differing_columns": cols}


# ------------------------------------------------------------------------------------------ helpers
def ray_retries(tb: Testbed, run_id: str) -> dict:
    """Attempts Ray made for the run's trainings (state API): retries = attempts beyond the first."""
    ids = {r["task_id"] for r in real_rows(tb, run_id) if r["kind"] == "real"}
    tasks = tb.tasks("train_ppo")
    att: dict[str, list] = {}
    for t in tasks:
        att.setdefault(t.get("task_id"), []).append((t.get("attempt_number", 0), t.get("state"), t.get("error_type")))
    mine = {k: v for k, v in att.items() if k in ids}
    return {"ray_retries": sum(max(a[0] for a in v) for v in mine.values()),
            "retry_errors": sorted({a[2] for v in mine.values() for a in v if a[2]}),
            "state_api_tasks": len(tasks)}


def deadline_resubmits(tb: Testbed, since: int) -> int:
    log = tb.logs / "head-serve.log"
    try:
        text = log.read_bytes()[since:].decode(errors="replace")
    except OSError:
        return 0
    return text.count("cancelled and resubmitted")


def serve_log_size(tb: Testbed) -> int:
    try:
        return (tb.logs / "head-serve.log").stat().st_size
    except OSError:
        return 0


def training_worker(tb: Testbed, timeout: float = 240, want_stored: Watch | None = None) -> str:
    """A worker host that is training now (after the run stored one result, if ``want_stored``)."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if want_stored is None or want_stored.evals() >= 1 or time.monotonic() > end - timeout / 2:
            for name, h in tb.hosts.items():
                if h.worker and tb.training_pids(name):
                    return name
        time.sleep(0.2)
    raise TimeoutError("no worker ever trained")


def all_workers_training(tb: Testbed, timeout: float = 240) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        ws = [n for n, h in tb.hosts.items() if h.worker]
        if ws and all(tb.training_pids(n) for n in ws):
            return True
        time.sleep(0.2)
    return False


def finish(tb: Testbed, name: str, run_id: str, w: Watch, t_start: float, t_fault: tuple[float, float] | None,
           base_id: str | None, log_at: int, manual: str = "none", extra: dict | None = None) -> dict:
    status = w.wait_done()
    row = {"scenario": name, "run_id": run_id, "final_status": status, "wall_s": round(time.monotonic() - t_start, 1),
           "longest_gap_s": w.longest_gap(), "manual_steps": manual}
    if t_fault:
        row["fault_s"] = round(t_fault[1] - t_fault[0], 1)
        row["go_on_after_fault_s"] = w.go_on_after(t_fault[1])
        row["rest_during_fault"] = w.during(*t_fault)
    row.update(extra or {})
    row["archive"] = archive_check(tb, run_id, CONFIG["max_evals"])
    row["comparison"] = compare(tb, run_id, base_id)
    row.update(ray_retries(tb, run_id))
    row["deadline_resubmits"] = deadline_resubmits(tb, log_at)
    go = row.get("go_on_after_fault_s")
    row["survived"] = bool(row["archive"]["ok"] and row["comparison"].get("same_as_baseline") is not False
                           and (go is None or go <= 60))
    return row


def launch(tb: Testbed, run_id: str) -> tuple[Watch, float]:
    t0 = time.monotonic()
    rid = tb.launch({**CONFIG, "run_id": run_id})
    return Watch(tb, rid), t0


# ------------------------------------------------------------------------------------------ scenarios
def s_baseline(tb: Testbed, base_id: str | None) -> dict:
    log_at = serve_log_size(tb)
    job = tb.job_submit("job0", job_flags())
    w, t0 = launch(tb, "base")
    row = finish(tb, "0 baseline (REST) + ray job", "base", w, t0, None, None, log_at)
    jw = Watch(tb, "job0")
    row["job_run"] = {"submit_rc": job.returncode, "status": jw.wait_done(300),
                      "archive": archive_check(tb, "job0", CONFIG["max_evals"]), "comparison": compare(tb, "job0", "base")}
    row["workers_see_archive"] = {n: tb.sees_archive(n) for n, h in tb.hosts.items() if h.worker}
    row["head_sees_archive"] = tb.sees_archive("head")
    row["survived"] = bool(row["archive"]["ok"] and row["job_run"]["archive"]["ok"]
                           and row["job_run"]["comparison"]["same_as_baseline"]
                           and not any(row["workers_see_archive"].values()) and row["head_sees_archive"])
    return row


def _cut_for(tb: Testbed, name: str, seconds: float, base_id: str | None) -> dict:
    log_at = serve_log_size(tb)
    w, t0 = launch(tb, name.split()[1])
    host = training_worker(tb, want_stored=w)
    ip = tb.hosts[host].ip
    a = time.monotonic()
    tb.cut(host)
    time.sleep(seconds)
    tb.restore(host)
    b = time.monotonic()
    extra = {"host": host, "cut_at_evals": w.evals() if w.samples else None}
    try:
        extra["rejoined_after_s"] = round(_wait_ip(tb, ip, 180), 1)  # the node alive again (same or restarted raylet)
    except TimeoutError:
        extra["rejoined_after_s"] = None
    return finish(tb, name, name.split()[1], w, t0, (a, b), base_id, log_at, extra=extra)


def _wait_ip(tb: Testbed, ip: str, timeout: float) -> float:
    t0 = time.monotonic()
    end = t0 + timeout
    while time.monotonic() < end:
        if ip in tb.alive_ips():
            return time.monotonic() - t0
        time.sleep(1)
    raise TimeoutError(ip)


def s_longcut(tb, base_id):
    return _cut_for(tb, "1 longcut", 45, base_id)


def s_shortcut(tb, base_id):
    return _cut_for(tb, "2 shortcut", 5, base_id)


def s_cut(tb, base_id, seconds: float):
    """A training worker's link cut for ``seconds`` (the slow test's scenario)."""
    return _cut_for(tb, f"cut cut{int(seconds)}", seconds, base_id)


def s_hostkill(tb: Testbed, base_id: str | None) -> dict:
    log_at = serve_log_size(tb)
    w, t0 = launch(tb, "hostkill")
    host = training_worker(tb, want_stored=w)
    a = time.monotonic()
    killed = tb.kill_host(host)
    time.sleep(5)
    new = tb.add_worker()
    _wait_ip(tb, new.ip, 180)
    b = time.monotonic()  # the fault ends when the new host has joined
    return finish(tb, "3 hostkill + new host", "hostkill", w, t0, (a, b), base_id, log_at,
                  extra={"host": host, "processes_killed": killed, "new_host": new.name,
                         "new_host_join_s": round(b - a - 5, 1)})


def s_flap(tb: Testbed, base_id: str | None) -> dict:
    log_at = serve_log_size(tb)
    w, t0 = launch(tb, "flap")
    host = training_worker(tb, want_stored=w)
    a = time.monotonic()
    for _ in range(5):
        tb.cut(host)
        time.sleep(3)
        tb.restore(host)
        time.sleep(3)
    b = time.monotonic()
    return finish(tb, "4 flap (3 s down / 3 s up x5)", "flap", w, t0, (a, b), base_id, log_at, extra={"host": host})


def s_coordkill(tb: Testbed, base_id: str | None) -> dict:
    log_at = serve_log_size(tb)
    w, t0 = launch(tb, "coordkill")
    both = all_workers_training(tb)
    a = time.monotonic()
    tb.kill_coordinator()
    time.sleep(3)
    tb.start_coordinator()
    tb.wait_coordinator()
    b = time.monotonic()
    return finish(tb, "5 coordinator killed + restarted", "coordkill", w, t0, (a, b), base_id, log_at,
                  manual="none (restart `aiea serve`: a supervisor's job)",
                  extra={"both_workers_training_at_kill": both})


def s_headkill(tb: Testbed, base_id: str | None) -> dict:
    log_at = 0  # a new coordinator log segment follows the restart
    job = tb.job_submit("headjob", job_flags())
    jobdir = tb.archive / "headjob" / "evaluations"
    end = time.monotonic() + 300  # the job's driver has started and stored something: a real resume later
    while time.monotonic() < end and not (jobdir.exists() and any(jobdir.glob("*.parquet"))):
        time.sleep(1)
    w, t0 = launch(tb, "headkill")
    both = all_workers_training(tb)
    a = time.monotonic()
    killed = tb.kill_host("head")
    time.sleep(5)
    tb.restart_head()
    tb.wait_coordinator(180)
    workers = [h.ip for h in tb.hosts.values() if h.worker]
    try:
        rejoin = round(tb.wait_nodes(1 + len(workers), 240), 1)
    except TimeoutError:
        rejoin = None
    b = time.monotonic()
    row = finish(tb, "6 head host killed + restarted", "headkill", w, t0, (a, b), base_id, log_at,
                 manual="restart the head: `ray start --head ...` + `aiea serve` (resumes runs)",
                 extra={"processes_killed": killed, "both_workers_training_at_kill": both,
                        "workers_rejoined_after_head_s": rejoin, "job_submit_rc": job.returncode})
    jw = Watch(tb, "headjob")
    row["job_run"] = {"status": jw.wait_done(), "archive": archive_check(tb, "headjob", CONFIG["max_evals"]),
                      "comparison": compare(tb, "headjob", base_id)}
    row["survived"] = bool(row["survived"] and row["job_run"]["archive"]["ok"])
    return row


SCENARIOS = {"0": s_baseline, "1": s_longcut, "2": s_shortcut, "3": s_hostkill, "4": s_flap, "5": s_coordkill,
             "6": s_headkill}


def run_scenarios(which: list[str], tb: Testbed, log=print) -> list[dict]:
    rows = []
    base = None
    for k in which:
        t = time.monotonic()
        try:
            row = SCENARIOS[k](tb, base)
        except Exception as exc:  # one broken scenario must not hide the others' results
            row = {"scenario": k, "survived": False, "error": f"{type(exc).__name__}: {exc}"}
        row["scenario_s"] = round(time.monotonic() - t, 1)
        if k == "0" and row.get("archive", {}).get("ok"):
            base = "base"
        rows.append(row)
        log(row)
    return rows


def logs_dir(tb: Testbed) -> Path:
    return tb.logs
