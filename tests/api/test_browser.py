"""The dashboard in a real browser against the real coordinator (issue #6, part 4).

Starts ``python -m api.serve`` on a free port with a fresh archive, drives Debian's Chromium with
Playwright: token from the URL, launch form -> a tiny AIEA run (real Ray + PPO), the runs list, the
run page updating live until the run completes, the robot animation playing, a screenshot, and no
console errors. Skipped (with the reason) where Playwright, Chromium or ``api.serve`` is missing.
"""

from __future__ import annotations

import importlib.util
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path
from urllib.parse import unquote

import pytest

pytestmark = pytest.mark.slow  # the browser (Chromium) against a served coordinator

ROOT = Path(__file__).resolve().parents[2]
CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_ARGS = ["--no-sandbox", "--disable-background-networking", "--disable-gpu", "--disable-component-update",
                 "--disable-sync", "--no-first-run"]
TOKEN = "browser-test-token"
TERMINAL = ("completed", "failed", "cancelled")

sync_api = pytest.importorskip("playwright.sync_api", reason="playwright is not installed (pip install playwright)")
if not CHROMIUM.exists():
    pytest.skip(f"no Chromium at {CHROMIUM} (apt-get install chromium); Playwright's own browsers are not downloaded",
                allow_module_level=True)


def _has_serve() -> bool:
    try:
        return importlib.util.find_spec("api.serve") is not None
    except ImportError:
        return False


if not _has_serve():
    pytest.skip("api/serve.py (the coordinator's entry point) is not there", allow_module_level=True)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    """The real coordinator in a subprocess: (base url, token, log path)."""
    tmp = tmp_path_factory.mktemp("browser")
    port = _free_port()
    log_path = tmp / "server.log"
    env = {k: v for k, v in os.environ.items() if k != "RAY_ADDRESS"}  # never a stray cluster
    env.update(AIEA_API_TOKEN=TOKEN, RAY_USAGE_STATS_ENABLED="0", PYTHONUNBUFFERED="1")
    with open(log_path, "wb") as log:
        proc = subprocess.Popen(
            [sys.executable, "-m", "api.serve", "--host", "127.0.0.1", "--port", str(port), "--archive", str(tmp / "archive")],
            cwd=ROOT, env=env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
    base = f"http://127.0.0.1:{port}"
    deadline = time.monotonic() + 90
    try:
        while True:
            if proc.poll() is not None:
                pytest.fail(f"`python -m api.serve` exited with {proc.returncode} before serving (does api/serve.py "
                            f"run as a module with --host/--port/--archive?):\n{log_path.read_text()[-4000:]}")
            try:
                with urllib.request.urlopen(base + "/api/health", timeout=2) as r:
                    if r.status == 200:
                        break
            except OSError:
                pass
            if time.monotonic() > deadline:
                pytest.fail(f"api.serve did not answer /api/health in 90 s:\n{log_path.read_text()[-4000:]}")
            time.sleep(0.3)
        yield base, TOKEN, log_path
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait(timeout=10)


def test_dashboard_launch_watch_animate(server, tmp_path):
    base, token, log_path = server
    artifacts = Path(os.environ.get("AIEA_TEST_ARTIFACTS", tmp_path))
    artifacts.mkdir(parents=True, exist_ok=True)
    t0 = time.monotonic()
    console_errors: list[str] = []

    with sync_api.sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=str(CHROMIUM), headless=True, args=CHROMIUM_ARGS)
        try:
            page = browser.new_page(viewport={"width": 1300, "height": 900})
            page.set_default_timeout(60_000)
            page.on("console", lambda m: console_errors.append(f"console.{m.type}: {m.text} ({m.location.get('url', '')})")
                    if m.type == "error" else None)
            # streams closed by the page, or requests cut by a navigation, are not errors
            page.on("requestfailed", lambda r: console_errors.append(f"request failed: {r.url} {r.failure}")
                    if "/events" not in r.url and "ERR_ABORTED" not in (r.failure or "") else None)
            page.on("pageerror", lambda e: console_errors.append(f"page error: {e}"))

            # token: taken from the URL once, kept in localStorage, stripped from the address bar
            page.goto(f"{base}/?token={token}")
            page.wait_for_selector("#runs-table")
            assert "token" not in page.url
            assert page.evaluate("localStorage.getItem('aiea_token')") == token
            sync_api.expect(page.locator("#token-state")).to_have_text("token saved")

            # launch form -> 201 -> the run page
            page.click("#nav-launch")
            page.wait_for_selector("#launch-form[data-ready=true]")
            page.select_option("#launch-task", "Walker-v0")
            page.select_option("#launch-algorithm", "aiea")
            # the form opens on the quick preset with its estimate; paper is one click away
            sync_api.expect(page.locator("#launch-preset-quick")).to_have_attribute("aria-pressed", "true")
            sync_api.expect(page.locator("#launch-estimate")).to_contain_text("min CPU")
            page.click("#launch-preset-paper")
            sync_api.expect(page.locator("#launch-max_evals")).to_have_value("")
            sync_api.expect(page.locator("#launch-estimate")).to_contain_text("100 PPO trainings of 500 updates")
            for name, value in {"seed": "0", "pop_size": "2", "max_evals": "4", "ppo_updates": "1",
                                "ppo_steps": "16", "eval_every": "1", "audit": ""}.items():
                page.fill(f"#launch-{name}", value)
            sync_api.expect(page.locator("#launch-preset-state")).to_have_text("custom settings")
            page.click("#launch-submit")
            page.wait_for_url(re.compile(r".*#/runs/.+"), timeout=30_000)
            run_id = unquote(page.url.split("#/runs/", 1)[1])
            assert page.locator("#launch-error").count() == 0

            # it is in the runs list; open its page from there
            page.click("#nav-runs")
            row = page.locator(f'#runs-table tr[data-run-id="{run_id}"]')
            sync_api.expect(row).to_be_visible()
            sync_api.expect(row.locator("td").nth(2)).to_have_text("Walker-v0")
            row.locator("a.run-link").click()
            page.wait_for_selector("#run-status")
            page.evaluate("window.__sameDocument = true")  # everything below must arrive without a reload

            # status and evaluation count update live until the run completes
            seen: list[tuple[str, str]] = []
            stream_states: set[str | None] = set()
            deadline = time.monotonic() + 150
            while time.monotonic() < deadline:
                state = (page.text_content("#run-status") or "", page.text_content("#run-evals") or "")
                stream_states.add(page.get_attribute("#run-live", "data-state"))
                if not seen or seen[-1] != state:
                    seen.append(state)
                if state[0] in TERMINAL:
                    break
                page.wait_for_timeout(200)
            print(f"run {run_id}: status/evals seen on the page: {seen}")
            assert seen[-1][0] == "completed", f"run did not complete: {seen}\n{log_path.read_text()[-3000:]}"
            sync_api.expect(page.locator("#run-evals")).to_have_text("4 / 4")
            counts = {s[1] for s in seen if re.fullmatch(r"\d+ / 4", s[1])}
            assert len(counts) >= 2, f"the evaluation count never changed on the page: {seen}"
            assert any(s[0] in ("pending", "running") for s in seen), f"never saw the run before it finished: {seen}"
            assert "live" in stream_states, f"the run's event stream never opened: {stream_states}"
            assert page.evaluate("window.__sameDocument === true")

            # curves and tables filled from the archive
            # a locator wait, not wait_for_function: that evaluates a string, which the page's CSP (no
            # 'unsafe-eval') rightly refuses
            sync_api.expect(page.locator("#best-curve")).to_have_attribute("data-points", "4")
            assert page.locator("#best-curve svg path.line").count() >= 1
            page.select_option("#eval-kind", "real")
            sync_api.expect(page.locator('#evals-table tbody tr[data-kind="real"]')).to_have_count(4)
            assert page.locator("#evals-table tbody tr[data-kind=real] svg.voxels").count() == 4

            # the best robot: its grid, and its animation playing (the frame step advances)
            sync_api.expect(page.locator("#best-body svg.voxels")).to_be_visible()
            page.wait_for_selector("#robot-canvas[data-state=playing]", timeout=90_000)
            steps = set()
            for _ in range(8):
                steps.add(page.text_content("[data-testid=frame-step]"))
                page.wait_for_timeout(250)
            assert len(steps) >= 3, f"animation did not advance: frame steps {steps}"
            assert all(s.isdigit() for s in steps), steps

            # any evaluation row animates its design
            page.locator('#evals-table tbody tr[data-kind=real][data-eval-id="0"]').click()
            page.wait_for_selector('#robot-canvas[data-eval-id="0"][data-state=playing]', timeout=60_000)
            page.click("#robot-play")  # pause
            sync_api.expect(page.locator("#robot-canvas")).to_have_attribute("data-state", "paused")
            page.click("#robot-play")  # play again
            sync_api.expect(page.locator("#robot-canvas")).to_have_attribute("data-state", "playing")
            best_eval = page.get_attribute("#best-body", "data-eval-id")
            page.click("#robot-show-best")  # back to the best design for the picture
            page.wait_for_selector(f'#robot-canvas[data-eval-id="{best_eval}"][data-state=playing]', timeout=60_000)
            page.wait_for_timeout(1500)

            # the best robot leaves as a zip of `aiea export`'s files
            with page.expect_download(timeout=120_000) as download:
                page.click("#run-export")
            import zipfile

            with zipfile.ZipFile(download.value.path()) as z:
                names = {n.split("/", 1)[1] for n in z.namelist()}
            assert {"policy.zip", "vecnormalize.json", "body.json", "actions.npy", "robot.gif"} <= names, names

            shot = artifacts / "dashboard.png"
            page.screenshot(path=str(shot), full_page=True)
            print(f"dashboard screenshot: {shot}")

            # compare view of this run
            page.goto(f"{base}/#/compare?ids={run_id}")
            page.wait_for_selector("#compare-chart svg [data-testid=compare-series]")
            page.screenshot(path=str(artifacts / "compare.png"), full_page=True)
        finally:
            browser.close()

    assert not console_errors, "browser console errors:\n" + "\n".join(console_errors)
    print(f"browser test took {time.monotonic() - t0:.1f} s")
    if os.environ.get("AIEA_TEST_ARTIFACTS"):
        shutil.copy(log_path, artifacts / "server.log")


def test_launch_form_is_runconfigs_own_fields(server):
    """The form is built from the OpenAPI schema: every RunConfig field and every RunConfig.ppo field has
    an input; a changed PPO setting goes into the request as ``ppo: {...}`` (the rest stay out), and a
    422 on a nested field marks that field."""
    from aiea_service.config import RunConfig
    from aiea_service.control.ppo_config import PPOHyper

    base, token, _ = server
    with sync_api.sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=str(CHROMIUM), headless=True, args=CHROMIUM_ARGS)
        try:
            page = browser.new_page()
            page.goto(f"{base}/?token={token}#/launch")
            page.wait_for_selector("#launch-form[data-ready=true]")
            for name in RunConfig.model_fields:
                if name != "ppo":
                    assert page.locator(f"#launch-{name}").count() == 1, name
            for name in PPOHyper.model_fields:
                assert page.locator(f"#launch-ppo-{name}").count() == 1, name
            page.click("#launch-ppo summary")
            page.fill("#launch-ppo-learning_rate", "0.001")
            sync_api.expect(page.locator("#launch-preview")).to_contain_text('"learning_rate": 0.001')
            sync_api.expect(page.locator("#launch-preview")).to_contain_text("--ppo-learning-rate 0.001")
            assert '"n_epochs"' not in page.locator("#launch-preview").inner_text()  # unchanged: not sent
            page.fill("#launch-ppo-gamma", "2")  # above its bound: the server's 422 names ppo.gamma
            page.click("#launch-submit")
            sync_api.expect(page.locator("#launch-ppo-gamma-error")).to_contain_text("less than or equal to 1")
        finally:
            browser.close()
