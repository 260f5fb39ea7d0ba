"""The `aiea` command line: contract outputs and one-line errors for bad input."""

import json
import subprocess
import sys

import numpy as np
import pytest

from aiea_service.cli import main
from tests.conftest import load_case


def run_cli(*args, timeout=300):
    r = subprocess.run([sys.executable, "-m", "aiea_service", *map(str, args)], capture_output=True, text=True,
                       timeout=timeout)
    return r.returncode, r.stdout, r.stderr


@pytest.fixture
def case_files(tmp_path):
    case = load_case("Carrier-v0__rand1__sine.npz")
    body = tmp_path / "body.json"
    body.write_text(json.dumps(case["body"].tolist()))
    acts = tmp_path / "a.npy"
    np.save(acts, case["actions"][:50])
    return case, body, acts


def test_tasks_json(capsys):
    assert main(["tasks", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    walker = next(r for r in rows if r["id"] == "Walker-v0")
    assert walker["max_steps"] == 500 and walker["budget"] == 100 and walker["difficulty"] == "easy"


def test_task_info_full_body(tmp_path, capsys):
    body = tmp_path / "b.json"
    body.write_text(json.dumps(np.full((5, 5), 4).tolist()))
    assert main(["task-info", "Walker-v0", "--body", str(body), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info == {**info, "obs_dim": 74, "act_dim": 25, "max_steps": 500}


def test_replay_single_matches_evogym_prefix(case_files, capsys):
    case, body, acts = case_files
    assert main(["replay", "Carrier-v0", "--body", str(body), "--actions", str(acts), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["steps"] == 50 and not out["terminated"] and not out["truncated"]
    assert len(out["com"]) == 51 and len(out["rewards"]) == 50 and len(out["package_com"]) == 51
    np.testing.assert_allclose(out["com"], case["com"][:51], atol=1e-6)
    np.testing.assert_allclose(out["rewards"], case["reward"][:50], atol=1e-6)
    np.testing.assert_allclose(out["obs0"], case["obs0"], atol=1e-9)


def test_replay_manifest_batched_in_order(tmp_path, capsys):
    entries = []
    for i, name in enumerate(["Walker-v0__rand2__random.npz", "Carrier-v0__fixed__ones.npz",
                              "Walker-v0__fixed__sine.npz"]):
        c = load_case(name)
        np.save(tmp_path / f"a{i}.npy", c["actions"][: 30 + 10 * i])
        entries.append({"task": str(c["task"]), "body": c["body"].tolist(), "actions": f"a{i}.npy"})
    (tmp_path / "m.json").write_text(json.dumps(entries))
    assert main(["replay", "--manifest", str(tmp_path / "m.json"), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert [o["task"] for o in out] == ["Walker-v0", "Carrier-v0", "Walker-v0"]
    assert [o["steps"] for o in out] == [30, 40, 50]
    assert out[0]["package_com"] is None and out[1]["package_com"] is not None


@pytest.mark.slow  # a CLI subprocess
def test_bench_sim_json():
    rc, out, err = run_cli("bench", "sim", "--batch", "2", "--steps", "5", "--json")
    assert rc == 0, err
    res = json.loads(out.strip().splitlines()[-1])
    for key in ("env_steps_per_s", "batch", "steps", "compile_s", "cpu_s"):
        assert key in res
    assert res["batch"] == 2 and res["steps"] == 5 and res["env_steps_per_s"] > 0


def test_render_png_shows_the_robot(case_files, tmp_path):
    from PIL import Image

    _, body, acts = case_files
    out = tmp_path / "frame.png"
    assert main(["render", "Carrier-v0", "--body", str(body), "--actions", str(acts), "--out", str(out)]) == 0
    img = np.asarray(Image.open(out).convert("RGB")).astype(int)
    orange = (np.abs(img - [253, 142, 63]).sum(axis=2) < 10).sum()  # horizontal actuators
    blue = (np.abs(img - [109, 175, 214]).sum(axis=2) < 10).sum()  # vertical actuators
    assert orange + blue > 200


BAD_INPUT_SCRIPT = r"""
import json, sys, numpy as np
from pathlib import Path
from aiea_service.cli import main
d = Path(sys.argv[1])
def body(name, data):
    p = d / name; p.write_text(json.dumps(data)); return str(p)
ok = body("ok.json", [[3, 3, 3], [3, 0, 3]])
(d / "j.txt").write_text("{not json")
np.save(d / "a5.npy", np.ones((10, 5))); np.save(d / "a4.npy", np.ones((10, 4)))
nan = np.ones((10, 5)); nan[3, 2] = np.nan; np.save(d / "nan.npy", nan)
inf = np.ones((10, 5)); inf[0, 0] = np.inf; np.save(d / "inf.npy", inf)
cases = {
  "unknown_task": ["task-info", "Nope-v9", "--body", ok],
  "ragged": ["task-info", "Walker-v0", "--body", body("r.json", [[3, 3], [3]])],
  "bad_code": ["task-info", "Walker-v0", "--body", body("c.json", [[3, 7]])],
  "one_d": ["task-info", "Walker-v0", "--body", body("d.json", [3, 3])],
  "disconnected": ["task-info", "Walker-v0", "--body", body("x.json", [[3, 0, 3]])],
  "no_actuator": ["task-info", "Walker-v0", "--body", body("n.json", [[1, 2], [2, 1]])],
  "empty": ["task-info", "Walker-v0", "--body", body("e.json", [[0, 0], [0, 0]])],
  "not_json": ["task-info", "Walker-v0", "--body", str(d / "j.txt")],
  "missing_file": ["task-info", "Walker-v0", "--body", str(d / "nope.json")],
  "overlap": ["task-info", "Carrier-v0", "--body", body("big.json", [[3] * 5] + [[3, 0, 0, 0, 0]] * 6)],
  "wrong_width": ["replay", "Walker-v0", "--body", ok, "--actions", str(d / "a4.npy")],
  "nan": ["replay", "Walker-v0", "--body", ok, "--actions", str(d / "nan.npy")],
  "inf": ["replay", "Walker-v0", "--body", ok, "--actions", str(d / "inf.npy")],
}
res = {k: main(v) for k, v in cases.items()}
print(json.dumps({"rc": res, "taichi_imported": "taichi" in sys.modules}))
"""


@pytest.mark.slow  # a CLI subprocess (a fresh one: Taichi must not be imported)
def test_bad_input_one_line_errors_before_taichi(tmp_path):
    r = subprocess.run([sys.executable, "-c", BAD_INPUT_SCRIPT, str(tmp_path)], capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 0, r.stderr
    result = json.loads(r.stdout.strip().splitlines()[-1])
    assert all(rc == 2 for rc in result["rc"].values()), result
    assert not result["taichi_imported"]  # validated before the heavy libraries load
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == len(result["rc"]) and all(ln.startswith("aiea: error: ") for ln in lines)
    text = r.stderr
    for needle in ("unknown task 'Nope-v9'", "invalid voxel code 7", "not 4-connected", "no actuator",
                   "no voxels", "not valid JSON", "not found", "overlaps", "4 columns but the body has 5",
                   "non-finite value (nan) at row 3, column 2", "non-finite value (inf)"):
        assert needle in text, needle


@pytest.mark.slow  # a CLI subprocess
def test_cli_error_exit_code_via_console_entry(tmp_path):
    rc, out, err = run_cli("replay", "Walker-v0", "--body", tmp_path / "missing.json", "--actions", "x.npy")
    assert rc == 2 and err.strip().count("\n") == 0 and "body file not found" in err and "Traceback" not in err


def test_rollout_geometry_for_a_browser():
    from aiea_service.render import rollout_geometry

    body = np.array([[3, 3], [3, 3]])
    frames = rollout_geometry("Walker-v0", body, np.full((10, 4), 1.4), every=5)
    assert [f["step"] for f in frames] == [0, 5, 10]
    robot = [p for p in frames[-1]["polygons"] if p["object"] == "robot"]
    assert len(robot) == 4 and all(len(p["corners"]) == 4 for p in robot)
    assert {p["material"] for p in robot} == {3}
    assert any(p["object"] == "ground" for p in frames[0]["polygons"])


def test_render_gif_animates(case_files, tmp_path):
    from PIL import Image

    _, body, acts = case_files
    out = tmp_path / "roll.gif"
    assert main(["render", "Carrier-v0", "--body", str(body), "--actions", str(acts), "--out", str(out),
                 "--every", "10"]) == 0
    img = Image.open(out)
    assert img.n_frames == 6  # reset frame + one every 10 of 50 steps


def test_run_engine_flags(tmp_path, capsys):
    tiny = ["run", "--task", "Walker-v0", "--pop-size", "2", "--max-evals", "2", "--ppo-updates", "1",
            "--ppo-steps", "16", "--eval-every", "1", "--local", "--archive", str(tmp_path), "--quiet", "--json"]
    assert main([*tiny, "--run-id", "g0", "--ppo-group-size", "0"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and err == "aiea: error: --ppo-group-size must be >= 1"
    with pytest.raises(SystemExit) as exc:  # argparse's own choice check
        main([*tiny, "--run-id", "g1", "--ppo-engine", "nope"])
    assert exc.value.code == 2 and "invalid choice: 'nope'" in capsys.readouterr().err
    assert main([*tiny, "--run-id", "g2", "--ppo-engine", "sb3", "--ppo-group-size", "2"]) == 0
    assert json.loads((tmp_path / "g2" / "manifest.json").read_text())["config"]["ppo_engine"] == "sb3"
