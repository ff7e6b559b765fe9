"""The Prefect UI in a real browser (slow tier): a server, the quick flow and its cached rerun,
the deployments, then headless Chromium over the UI, checking the text of each page (the flow
run, its task runs Completed then Cached, a stage's link, table and markdown artifacts, the
nightly deployment and its schedule) and saving a screenshot of each in the test's folder."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from tests.ops import free_port

REPO = Path(__file__).resolve().parents[2]
pytestmark = pytest.mark.slow


def _cli(env, *args, timeout=900):
    proc = subprocess.run([sys.executable, "-m", "flows.cli", *args], cwd=REPO, env=env, capture_output=True,
                          text=True, timeout=timeout)  # fmt: skip
    assert proc.returncode == 0, f"gen2real {' '.join(args)}: {proc.stderr[-3000:]}"
    return proc.stdout


@pytest.fixture()
def ui(tmp_path):
    if shutil.which("chromium") is None:
        pytest.skip("needs Debian's chromium package (GEN2REAL_SLOW_DEPS=1 bash scripts/setup.sh)")
    env = {**os.environ, "GEN2REAL_HOME": str(tmp_path / "home")}
    env.pop("PREFECT_API_URL", None)
    doc = json.loads(_cli(env, "server", "start", "--port", str(free_port()), "--json", timeout=300))
    yield env, doc["ui"], doc["url"], tmp_path
    _cli(env, "server", "stop", timeout=120)


def _api(url, path, body=None):
    import httpx

    r = httpx.post(f"{url}{path}", json=body, timeout=30) if body is not None else httpx.get(f"{url}{path}", timeout=30)
    r.raise_for_status()
    return r.json()


def test_the_ui_shows_the_runs_their_cache_the_artifacts_and_the_nightly(ui):
    from tests.ops.browser import Browser

    env, ui_url, api_url, folder = ui
    shots = folder / "screenshots"
    shots.mkdir()
    first = json.loads(_cli(env, "run", "025_mug", "--profile", "quick", "--until", "scene", "--json"))
    second = json.loads(_cli(env, "run", "025_mug", "--profile", "quick", "--until", "scene", "--json"))
    assert {s["state"] for s in first["stages"]} == {"Completed"}
    assert {s["state"] for s in second["stages"]} == {"Cached"}
    _cli(env, "deploy", "--pool", "gen2real-ui", "--profile", "quick", timeout=300)
    arts = _api(api_url, "/artifacts/filter", {"artifacts": {"flow_run_id": {"any_": [first["flow_run_id"]]},
                                                             "key": {"like_": "scene-025-mug"}}})  # fmt: skip
    by_key = {a["key"]: a for a in arts}
    assert {"scene-025-mug", "scene-025-mug-metrics", "scene-025-mug-summary"} <= set(by_key), sorted(by_key)
    by_type = {"link": by_key["scene-025-mug"], "table": by_key["scene-025-mug-metrics"],
               "markdown": by_key["scene-025-mug-summary"]}  # fmt: skip
    assert [a["type"] for a in by_type.values()][1:] == ["table", "markdown"], [a["type"] for a in by_type.values()]
    nightly = _api(api_url, "/deployments/name/gen2real-nightly/gen2real-nightly")

    seen: dict[str, list[str]] = {}
    browser = Browser()
    try:

        def page(name, url, *needles, tab=None):
            browser.open(url)
            if tab:
                browser.wait_for(tab, timeout=90)
                browser.click_tab(tab)
            browser.wait_for(*needles, timeout=90)
            browser.js("[...document.querySelectorAll('button')].filter(b => b.innerText.trim() === 'Skip')"
                       ".forEach(b => b.click())")  # the community pop-up  # fmt: skip
            browser.screenshot(shots / f"{name}.png")
            seen[name] = list(needles)

        run1, run2 = first["flow_run_id"], second["flow_run_id"]
        page("flow_run_completed", f"{ui_url}/runs/flow-run/{run1}", "gen2real-object", "Completed", "collision-",
             "scene-", "2 Task runs", tab="Task Runs")  # fmt: skip
        page("flow_run_cached", f"{ui_url}/runs/flow-run/{run2}", "Cached", "collision-", "scene-", tab="Task Runs")
        page("artifact_link", f"{ui_url}/artifacts/artifact/{by_type['link']['id']}", "scene-025-mug", "Scene ")
        page("artifact_table", f"{ui_url}/artifacts/artifact/{by_type['table']['id']}", "scene-025-mug-metrics",
             "metric", "seconds.")  # fmt: skip
        page("artifact_markdown", f"{ui_url}/artifacts/artifact/{by_type['markdown']['id']}", "scene: 025_mug",
             "artifact", "parents")  # fmt: skip
        page("nightly_deployment", f"{ui_url}/deployments/deployment/{nightly['id']}", "gen2real-nightly",
             "At 02:00 AM")  # fmt: skip
    finally:
        browser.close()
    (folder / "checked.json").write_text(json.dumps(seen, indent=1))
    print(f"screenshots: {sorted(str(p) for p in shots.iterdir())}")
    assert len(list(shots.glob("*.png"))) == 6
