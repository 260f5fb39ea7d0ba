"""Longer Ray checks (issue 5's "Must show"), each in a subprocess with a hard timeout.

    python benchmarks/ray_checks.py                      # all sections
    python benchmarks/ray_checks.py --only multinode,fault --json out.json

Sections:
  multinode  a head plus a second raylet with its own CPUs (ray.cluster_utils.Cluster); a tiny AIEA
             run whose PPO tasks ran on both nodes (node ids in the archive)
  fault      the same, killing the second node's raylet while a training runs on it: the run
             finishes, eval ids are exactly 0..budget-1 once each, the lost task was retried on the head
  poolkill   ray.kill a simulator actor mid-batch: the batch completes, equal to a clean one
  jobsubmit  `ray start --head` + `ray job submit --working-dir . -- python -m workers.job run ...`
             (two runs at once on the one cluster), and a relative --archive refused
  scaling    one generation of 12 tiny PPO trainings at 1 vs 2 Ray CPUs: evaluations per minute
  driver     a small AIEA run on the Ray evaluator: the driver's own share of each generation's wall-clock
  surrogate  surrogate scoring of 40 candidates + error estimation: local vs a pool of 1 and 2 actors

Every figure printed is measured on the machine it runs on; this one has 2 vCPUs that deliver
about one core of compute, so 2 CPUs cannot be twice as fast as 1 here.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from workers.procs import descendants

ROOT = Path(__file__).resolve().parents[1]
PY = sys.executable
TIMEOUTS = {"multinode": 240, "fault": 300, "poolkill": 120, "jobsubmit": 420, "scaling": 360, "driver": 300,
            "surrogate": 240}
os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")


# ------------------------------------------------------------------------------------------------
# helpers (run inside a section's subprocess)

def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def real_rows(root, run_id):
    import pyarrow.dataset as ds

    rows = ds.dataset(Path(root) / run_id / "evaluations").to_table().to_pylist()
    return sorted((r for r in rows if r["kind"] == "real"), key=lambda r: r["eval_id"])


def two_node_cluster(dashboard: bool = False):
    import ray
    from ray.cluster_utils import Cluster

    head_args = {"num_cpus": 2, "include_dashboard": dashboard}
    if dashboard:
        head_args["dashboard_port"] = free_port()
    cluster = Cluster(initialize_head=True, head_node_args=head_args)
    second = cluster.add_node(num_cpus=1)
    cluster.wait_for_nodes()
    ray.init(address=cluster.address, logging_level="WARNING", log_to_driver=False)
    return cluster, cluster.head_node, second


def evaluator_near_head(head_id: str):
    """Pool of one actor pinned (softly) to the head: its 0.25 CPU stays off the 1-CPU second node."""
    from ray.util.scheduling_strategies import NodeAffinitySchedulingStrategy

    from workers.evaluator import RayEvaluator

    return RayEvaluator(pool_size=1, pool_scheduling_strategy=NodeAffinitySchedulingStrategy(head_id, soft=True))


def tiny_config(run_id: str, seed: int, pop: int = 4, evals: int = 6, updates: int = 2, steps: int = 64):
    from aiea_service.config import RunConfig

    return RunConfig(task="Walker-v0", seed=seed, pop_size=pop, max_evals=evals, ppo_updates=updates,
                     ppo_steps=steps, eval_every=updates, run_id=run_id)


# ------------------------------------------------------------------------------------------------
# sections

def sec_multinode() -> dict:
    from aiea_service.runs import start_run

    cluster, head, second = two_node_cluster()
    root = tempfile.mkdtemp(prefix="aiea-ray-mn-")
    try:
        ev = evaluator_near_head(head.node_id)
        t0 = time.perf_counter()
        s = start_run(tiny_config("mn", seed=1), root, evaluator=ev)
        wall = time.perf_counter() - t0
        ev.close()
        rows = real_rows(root, "mn")
        by_node = {}
        for r in rows:
            name = "head" if r["node_id"] == head.node_id else ("second" if r["node_id"] == second.node_id else "?")
            by_node.setdefault(name, []).append(r["eval_id"])
        return {"status": s.status, "evals": s.evals_used, "wall_s": round(wall, 1), "evals_by_node": by_node,
                "both_nodes": set(by_node) == {"head", "second"},
                "ok": s.status == "completed" and set(by_node) == {"head", "second"}}
    finally:
        import ray

        ray.shutdown()
        cluster.shutdown()


def _training_on(node) -> bool:
    raylet = node.all_processes["raylet"][0].process.pid
    return any("ray::train_ppo" in cmd for _, cmd in descendants(raylet))


def sec_fault() -> dict:
    import threading

    import ray

    from aiea_service.runs import start_run

    cluster, head, second = two_node_cluster(dashboard=True)
    root = tempfile.mkdtemp(prefix="aiea-ray-fault-")
    out: dict = {}
    try:
        ev = evaluator_near_head(head.node_id)
        box = {}

        def run():
            try:
                box["summary"] = start_run(tiny_config("fault", seed=2, evals=8, updates=4, steps=128), root,
                                           evaluator=ev)
            except BaseException as exc:  # reported below
                box["error"] = repr(exc)

        t0 = time.perf_counter()
        th = threading.Thread(target=run, daemon=True)  # the driver's loop in a thread; simulators stay in Ray
        th.start()
        def stored_on_second() -> list[int]:
            try:
                return [r["eval_id"] for r in real_rows(root, "fault") if r["node_id"] == second.node_id]
            except Exception:  # no rows yet
                return []

        # Kill while a training runs on the second node, preferably after it has finished one
        # already (so the archive keeps its rows and the lost one must be redone on the head).
        deadline, soft = time.time() + 150, time.time() + 90
        while time.time() < deadline:
            if _training_on(second) and (stored_on_second() or time.time() > soft):
                break
            time.sleep(0.05)
        if not _training_on(second):
            return {"ok": False, "error": "no training ever ran on the second node"}
        out["stored_from_second_before_kill"] = stored_on_second()
        kill_at = time.perf_counter() - t0
        cluster.remove_node(second, allow_graceful=False)  # SIGKILL its raylet and workers
        th.join(timeout=240)
        wall = time.perf_counter() - t0
        ev.close()
        if "summary" not in box:
            return {"ok": False, "error": box.get("error", "run did not finish in time")}
        s = box["summary"]
        rows = real_rows(root, "fault")
        ids = [r["eval_id"] for r in rows]
        nodes = {r["eval_id"]: ("head" if r["node_id"] == head.node_id else "second") for r in rows}
        out.update(status=s.status, evals=s.evals_used, wall_s=round(wall, 1), killed_at_s=round(kill_at, 1),
                   eval_ids=ids, unique=len(ids) == len(set(ids)),
                   exact=ids == list(range(s.evals_used)), all_ok=all(r["status"] == "ok" for r in rows),
                   node_of_eval=nodes)
        try:  # Ray's own record of the attempts (state API, needs the dashboard)
            from ray.util.state import list_tasks

            tasks = list_tasks(filters=[("name", "=", "train_ppo")], detail=True, limit=1000, raise_on_missing_output=False)
            attempts: dict = {}
            for t in tasks:
                attempts.setdefault(t.task_id, []).append(
                    {"attempt": t.attempt_number, "state": t.state,
                     "node": "head" if t.node_id == head.node_id else ("second" if t.node_id == second.node_id else t.node_id),
                     "error": t.error_type})
            retried = {tid: sorted(a, key=lambda x: x["attempt"]) for tid, a in attempts.items() if len(a) > 1}
            eval_of = {r["task_id"]: r["eval_id"] for r in rows}
            out["retried_tasks"] = {f"eval {eval_of.get(tid, '?')}": a for tid, a in retried.items()}
            out["retried_on_head"] = bool(retried) and all(a[-1]["node"] == "head" and a[-1]["state"] == "FINISHED"
                                                           for a in retried.values())
        except Exception as exc:
            out["state_api_error"] = repr(exc)
        out["ok"] = bool(s.status == "completed" and out["unique"] and out["exact"] and out["all_ok"]
                         and out.get("retried_on_head", True))
        return out
    finally:
        ray.shutdown()
        cluster.shutdown()


def sec_poolkill() -> dict:
    import numpy as np
    import ray

    from aiea_service.body import actuator_count, random_body
    from workers.sim_pool import SimPool

    ray.init(address="local", num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        rng = np.random.default_rng(9)
        bodies = [random_body(rng) for _ in range(32)]
        acts = [rng.uniform(0.6, 1.6, size=(500, actuator_count(b))) for b in bodies]
        pool = SimPool(2)
        pool.wait_ready(timeout=60)
        t0 = time.perf_counter()
        clean = pool.rollout("Walker-v0", bodies, acts, on_short="hold")
        t_clean = time.perf_counter() - t0
        t0 = time.perf_counter()
        p = pool.submit("Walker-v0", bodies, acts, on_short="hold")
        time.sleep(0.3)  # the chunks are running
        ray.kill(pool.actors[1], no_restart=True)
        got = pool.gather(p)
        t_kill = time.perf_counter() - t0
        same = all(np.array_equal(getattr(clean, k), getattr(got, k)) for k in ("returns", "steps", "terminated"))
        out = {"batch": 32, "steps": 500, "clean_s": round(t_clean, 2), "with_kill_s": round(t_kill, 2),
               "replaced": pool.replaced, "retried_chunks": pool.retried_chunks, "identical": same,
               "ok": same and pool.replaced == 1}
        pool.close()
        return out
    finally:
        ray.shutdown()


def _kill_tree(proc: subprocess.Popen) -> list[int]:
    """SIGTERM ``proc`` and every descendant of it (by pid), SIGKILL what is left after 15 s."""
    pids = [p for p, _ in descendants(proc.pid)] + [proc.pid]
    for p in pids:
        try:
            os.kill(p, signal.SIGTERM)
        except ProcessLookupError:
            pass
    deadline = time.time() + 15
    alive = pids
    while alive and time.time() < deadline:
        time.sleep(0.2)
        proc.poll()
        alive = [p for p in alive if Path(f"/proc/{p}").exists() and "(Z)" not in _state(p)]
    for p in alive:
        try:
            os.kill(p, signal.SIGKILL)
        except ProcessLookupError:
            pass
    proc.poll()
    return alive


def _alive(pid: int) -> bool:
    return Path(f"/proc/{pid}").exists() and "(Z)" not in _state(pid)


def _stop_head(proc: subprocess.Popen) -> dict:
    """Stop a `ray start --head --block` we started: SIGTERM it (it stops its own node's processes),
    then, after 40 s, SIGKILL whatever of its process tree is left (by pid; never `ray stop`, which
    would stop every Ray on the machine)."""
    tree = [p for p, _ in descendants(proc.pid)]
    proc.send_signal(signal.SIGTERM)
    deadline = time.time() + 40
    while time.time() < deadline and any(_alive(p) for p in [proc.pid, *tree]):
        time.sleep(0.25)
        proc.poll()
    left = [p for p in [proc.pid, *tree] if _alive(p)]
    for p in left:
        try:
            os.kill(p, signal.SIGKILL)
        except ProcessLookupError:
            pass
    proc.poll()
    return {"head_processes": len(tree) + 1, "sigkilled": len(left)}


def _state(pid: int) -> str:
    try:
        st = Path(f"/proc/{pid}/stat").read_text()
        return "(" + st.rsplit(")", 1)[1].split()[0] + ")"
    except (OSError, IndexError):
        return "(X)"


def sec_jobsubmit() -> dict:
    ray_bin = str(Path(PY).with_name("ray"))
    gcs, dash = free_port(), free_port()
    tmp = Path(tempfile.mkdtemp(prefix="aiea-ray-job-"))
    archive = tmp / "archive"
    env = {k: v for k, v in os.environ.items() if k not in ("RAY_ADDRESS",)}
    env["RAY_USAGE_STATS_ENABLED"] = "0"
    env["PATH"] = f"{Path(PY).parent}{os.pathsep}{env.get('PATH', '')}"  # as an activated venv: the job's `python`
    # Ray 2.60 turns token authentication on for a local `ray start --head`; a client sends the
    # token (~/.ray/auth_token) only in token mode.
    env.setdefault("RAY_AUTH_MODE", "token")
    t0 = time.perf_counter()
    head = subprocess.Popen([ray_bin, "start", "--head", "--num-cpus", "3", f"--port={gcs}",
                             f"--dashboard-port={dash}", "--dashboard-host=127.0.0.1", "--include-dashboard=true",
                             "--disable-usage-stats", "--block"], env=env, cwd=tmp, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, start_new_session=True)
    out: dict = {}
    try:
        import urllib.error
        import urllib.request

        deadline = time.time() + 90
        while time.time() < deadline:
            try:
                urllib.request.urlopen(f"http://127.0.0.1:{dash}/api/version", timeout=2)
                break
            except urllib.error.HTTPError:  # 401 without the token: the server is up
                break
            except Exception:
                time.sleep(0.5)
        out["head_start_s"] = round(time.perf_counter() - t0, 1)
        tiny = ["--task", "Walker-v0", "--pop-size", "2", "--max-evals", "3", "--ppo-updates", "1", "--ppo-steps", "16",
                "--eval-every", "1", "--pool-size", "1", "--quiet", "--json"]
        addr = f"http://127.0.0.1:{dash}"

        def submit(run_id, archive_arg, wait=True):
            cmd = [ray_bin, "job", "submit", "--address", addr, "--working-dir", str(ROOT), "--submission-id",
                   f"{run_id}-{os.getpid()}"]
            if not wait:
                cmd.append("--no-wait")
            cmd += ["--", "python", "-m", "workers.job", "run", *tiny, "--run-id", run_id, "--archive", archive_arg]
            return subprocess.run(cmd, env=env, cwd=ROOT, capture_output=True, text=True, timeout=300)

        t1 = time.perf_counter()
        a = submit("jobA", str(archive), wait=False)  # two runs on one cluster at once
        b = submit("jobB", str(archive), wait=True)
        os.environ["RAY_AUTH_MODE"] = env["RAY_AUTH_MODE"]
        from ray.job_submission import JobSubmissionClient

        client = JobSubmissionClient(addr)
        jobs = {}
        deadline = time.time() + 240
        while time.time() < deadline:
            st = str(client.get_job_status(f"jobA-{os.getpid()}"))
            if st.split(".")[-1] in ("SUCCEEDED", "FAILED", "STOPPED"):
                break
            time.sleep(1)
        timing = {}
        for rid in ("jobA", "jobB"):
            info = client.get_job_info(f"{rid}-{os.getpid()}")
            jobs[rid] = str(info.status).split(".")[-1]
            if info.start_time and info.end_time:
                timing[rid] = round((info.end_time - info.start_time) / 1000, 1)
        out["job_durations"] = timing
        out["jobA_log_tail"] = client.get_job_logs(f"jobA-{os.getpid()}")[-600:]
        if b.returncode != 0:
            out["jobB_tail"] = (b.stdout + b.stderr)[-800:]
        out["two_jobs_wall_s"] = round(time.perf_counter() - t1, 1)
        out["submit_a_rc"] = a.returncode
        out["jobs"] = jobs
        runs = {}
        for rid in ("jobA", "jobB"):
            man = archive / rid / "manifest.json"
            if man.exists():
                rows = real_rows(archive, rid)
                runs[rid] = {"status": json.loads(man.read_text())["status"], "real_rows": len(rows),
                             "node_ids": sorted({r["node_id"][:12] for r in rows}),
                             "task_ids": len({r["task_id"] for r in rows})}
        out["archive_runs"] = runs
        bad = submit("jobRel", "relative-runs")
        text = bad.stdout + bad.stderr
        out["relative_archive_rc"] = bad.returncode
        out["relative_archive_refused"] = bad.returncode != 0 and "relative path, and this run is a Ray job" in text
        out["ok"] = (jobs.get("jobA") == "SUCCEEDED" and jobs.get("jobB") == "SUCCEEDED"
                     and all(r["status"] == "completed" and r["real_rows"] == 3 for r in runs.values())
                     and len(runs) == 2 and out["relative_archive_refused"])
        return out
    finally:
        out.update(_stop_head(head))


def sec_scaling_one(cpus: int) -> dict:
    import numpy as np
    import ray

    from aiea_service.body import random_body
    from aiea_service.control.ppo import PPOSettings
    from aiea_service.evolution.evaluator import RealRequest
    from workers.evaluator import RayEvaluator

    settings = PPOSettings(updates=4, n_steps=128, eval_every=4, engine="sb3")
    rng = np.random.default_rng(0)  # the same bodies at every CPU count
    t0 = time.perf_counter()
    ray.init(address="local", num_cpus=cpus, include_dashboard=False, log_to_driver=False)
    init_s = time.perf_counter() - t0
    ev = RayEvaluator()
    try:
        bodies = [random_body(rng) for _ in range(12)]

        def generation(n, base):
            reqs = [RealRequest(base + i, "Walker-v0", bodies[i], i, settings) for i in range(n)]
            before = dict(ev.stats)
            t = time.perf_counter()
            res = ev.evaluate(reqs, progress=lambda r: None)
            wall = time.perf_counter() - t
            wait = ev.stats["ray_wait_s"] - before["ray_wait_s"]
            assert all(r.status == "ok" for r in res), [r.error for r in res if r.status != "ok"]
            return wall, wait, len({r.worker for r in res})

        cold_wall, _, _ = generation(12, 0)  # fresh workers: imports, Taichi init, torch
        warm_wall, warm_wait, workers = generation(12, 100)
        return {"cpus": cpus, "ray_init_s": round(init_s, 1), "cold_wall_s": round(cold_wall, 1),
                "cold_evals_per_min": round(12 / cold_wall * 60, 1), "warm_wall_s": round(warm_wall, 1),
                "warm_evals_per_min": round(12 / warm_wall * 60, 1),
                "driver_share_of_warm_generation": round(1 - warm_wait / warm_wall, 4), "worker_processes": workers,
                "loadavg_1m_after": round(os.getloadavg()[0], 2),
                "ppo": "4 updates x 128 steps + 1 evaluation episode per training"}
    finally:
        ev.close()
        ray.shutdown()


def sec_scaling() -> dict:
    out = {}
    for cpus in (1, 2):
        r = subprocess.run([PY, __file__, "--child", f"scaling_one:{cpus}"], cwd=ROOT, capture_output=True, text=True,
                           timeout=170)
        out[f"{cpus}cpu"] = _last_json(r)
    a, b = out["1cpu"], out["2cpu"]
    if "warm_evals_per_min" in a and "warm_evals_per_min" in b:
        out["speedup_warm"] = round(b["warm_evals_per_min"] / a["warm_evals_per_min"], 2)
        out["ok"] = True
    return out


def sec_driver() -> dict:
    import ray

    from aiea_service.runs import start_run
    from workers.evaluator import RayEvaluator

    root = tempfile.mkdtemp(prefix="aiea-ray-driver-")
    ray.init(address="local", num_cpus=3, include_dashboard=False, log_to_driver=False)  # 2 PPO slots + the pool
    ev = RayEvaluator(pool_size=2)
    marks = []

    def on_progress(e):
        if e.get("event") == "generation":
            marks.append((e["generation"], time.perf_counter(), ev.stats["ray_wait_s"], e["evals_used"]))

    try:
        t0 = time.perf_counter()
        start = (None, t0, 0.0, 0)
        s = start_run(tiny_config("drv", seed=3, pop=6, evals=12, updates=2, steps=64), root, evaluator=ev,
                      on_progress=on_progress)
        gens = []
        prev = start
        for m in marks:
            wall, wait = m[1] - prev[1], m[2] - prev[2]
            gens.append({"generation": m[0], "trainings": m[3] - prev[3], "wall_s": round(wall, 2),
                         "driver_s": round(wall - wait, 3), "driver_share": round((wall - wait) / wall, 4)})
            prev = m
        return {"status": s.status, "evals": s.evals_used, "generations": gens,
                "max_driver_share": max(g["driver_share"] for g in gens),
                "rollout_calls": ev.stats["rollout_calls"], "rollouts": ev.stats["rollouts"],
                "taichi_imported_in_driver": "taichi" in sys.modules, "torch_imported_in_driver": "torch" in sys.modules,
                "ok": s.status == "completed" and "taichi" not in sys.modules}
    finally:
        ev.close()
        ray.shutdown()


def sec_surrogate() -> dict:
    import numpy as np
    import ray

    from aiea_service.body import actuator_count, random_body
    from aiea_service.evolution.designs import EvaluatedDesign
    from aiea_service.evolution.structures import mutate
    from aiea_service.evolution.surrogate import score_generation
    from workers.sim_pool import SimPool

    rng = np.random.default_rng(4)
    designs = []
    for i in range(10):
        b = random_body(rng)
        designs.append(EvaluatedDesign(i, b, rng.uniform(0.6, 1.6, size=(500, actuator_count(b))), float(rng.normal())))
    cands = []
    while len(cands) < 40:
        c = mutate(designs[len(cands) % 10].body, rng)
        if c is not None:
            cands.append(c)

    def score(fn):
        t = time.perf_counter()
        g = score_generation("Walker-v0", cands, designs, np.random.default_rng(0), {}, rollout_fn=fn)
        return {"wall_s": round(time.perf_counter() - t, 2), "candidates_s": round(g.candidate_wall_s, 2),
                "errors_s": round(g.error_wall_s, 2), "error_replays_env_steps": g.error_env_steps,
                "candidate_env_steps": g.candidate_env_steps, "scores": [s.score for s in g.scores]}

    ray.init(address="local", num_cpus=3, include_dashboard=False, log_to_driver=False)
    out = {}
    try:
        for size in (1, 2):
            pool = SimPool(size)
            pool.wait_ready(timeout=60)
            out[f"pool{size}"] = score(pool.rollout)
            pool.close()
    finally:
        ray.shutdown()
    from aiea_service.tasks.rollout import rollout  # the driver's own simulator only for the baseline

    score(rollout)  # warm (Taichi init + kernel load in this process)
    out["local_in_process"] = score(rollout)
    same = out["pool1"]["scores"] == out["pool2"]["scores"] == out["local_in_process"]["scores"]
    for v in out.values():
        v.pop("scores")
    out["identical_scores"] = same
    out["ok"] = same
    return out


SECTIONS = {"multinode": sec_multinode, "fault": sec_fault, "poolkill": sec_poolkill, "jobsubmit": sec_jobsubmit,
            "scaling": sec_scaling, "driver": sec_driver, "surrogate": sec_surrogate}


# ------------------------------------------------------------------------------------------------

def _last_json(r: subprocess.CompletedProcess) -> dict:
    for line in reversed((r.stdout or "").strip().splitlines()):
        if line.startswith("{"):
            try:
                return json.loads(line)
            except ValueError:
                break
    return {"ok": False, "rc": r.returncode, "stderr_tail": (r.stderr or "")[-1500:]}


def run_section(name: str) -> dict:
    t0 = time.perf_counter()
    proc = subprocess.Popen([PY, __file__, "--child", name], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, start_new_session=True)
    try:
        so, se = proc.communicate(timeout=TIMEOUTS[name])
        res = _last_json(subprocess.CompletedProcess(proc.args, proc.returncode, so, se))
    except subprocess.TimeoutExpired:
        _kill_tree(proc)
        res = {"ok": False, "error": f"hard timeout {TIMEOUTS[name]} s"}
    res["section_s"] = round(time.perf_counter() - t0, 1)
    return res


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--only", default=",".join(SECTIONS))
    ap.add_argument("--json", default=None, help="also write all results to this file")
    ap.add_argument("--child", default=None, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        name, _, arg = args.child.partition(":")
        res = sec_scaling_one(int(arg)) if name == "scaling_one" else SECTIONS[name]()
        print(json.dumps(res, default=str))
        return 0
    results = {}
    for name in args.only.split(","):
        print(f"== {name} (hard timeout {TIMEOUTS[name]} s)", flush=True)
        results[name] = run_section(name)
        print(json.dumps(results[name], indent=1, default=str), flush=True)
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=1, default=str))
    print("summary: " + ", ".join(f"{k} {'ok' if v.get('ok') else 'FAILED'}" for k, v in results.items()))
    return 0 if all(v.get("ok") for v in results.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
