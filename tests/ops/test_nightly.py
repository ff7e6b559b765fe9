"""The nightly evaluation: trend rows, regressions against the last night, plots and report, and
the flow's wiring (every object a row even when one fails, the webhook, a failed state on a
regression) with the per-object runs replaced by recorded summaries."""

from __future__ import annotations

import http.server
import json
import threading
from pathlib import Path
from typing import ClassVar

import pandas as pd
import pytest

from gen2real.ops import nightly as ops


def _summary(obj: str, seconds: dict[str, float], failed: str | None = None) -> dict:
    stages = [{"name": n, "state": "Completed", "artifact_id": None, "seconds": s} for n, s in seconds.items()]
    if failed:
        stages.append({"name": failed, "state": "Failed", "artifact_id": None, "seconds": 1.0})
    return {"object": obj, "stages": stages, "seconds": sum(seconds.values())}


def _row(night: str, date: str, obj: str, success: float, policy_s: float = 100.0, error: str | None = None,
         failed: str | None = None) -> dict:  # fmt: skip
    metrics = {"evaluate": {"residual.success_rate": success, "replay.success_rate": 0.5},
               "perception_quality": {"mpjpe_world_mm": 20.0, "add_s_mm": 3.0},
               "retarget": {"tip_error_mm_mean": 9.0}}  # fmt: skip
    summary = _summary(obj, {"scene": 0.05, "policy": policy_s}, failed)
    return ops.trend_row({"night": night, "date": date, "commit": "abc1234"}, obj, "quick", "d" * 16, summary,
                         error, metrics if error is None else {})  # fmt: skip


def test_trend_rows_append_and_read_back(tmp_path):
    path = tmp_path / "trend.parquet"
    ops.append_trend(path, [_row("n1", "2026-12-20T02:00:00+00:00", "025_mug", 1.0)])
    table = ops.append_trend(path, [_row("n2", "2026-12-21T02:00:00+00:00", "025_mug", 0.9)])
    assert list(table["night"]) == ["n1", "n2"]
    back = ops.read_trend(path)
    assert back["success.residual"].tolist() == [1.0, 0.9]
    assert back.loc[0, "seconds.policy"] == 100.0 and back.loc[0, "mpjpe_mm"] == 20.0
    assert pd.isna(back.loc[0, "success.absolute"])  # a variant not evaluated stays empty
    path.write_bytes(b"not parquet")
    with pytest.raises(ValueError, match="cannot be read"):
        ops.read_trend(path)


def test_regressions_against_the_last_night():
    rows = [_row("n1", "2026-12-20T02:00:00+00:00", o, 1.0) for o in ("025_mug", "011_banana", "003_cracker_box")]
    rows += [_row("n2", "2026-12-21T02:00:00+00:00", "025_mug", 0.85),  # -15 points
             _row("n2", "2026-12-21T02:00:00+00:00", "011_banana", 0.95, policy_s=200.0),  # -5 points, 2x slower
             _row("n2", "2026-12-21T02:00:00+00:00", "003_cracker_box", 0.0, error="boom", failed="parse")]  # fmt: skip
    table = pd.DataFrame(rows)
    found = ops.regressions(table, "n2", success_drop_points=10.0, wall_time_factor=1.5, min_stage_seconds=5.0)
    kinds = {(g.object, g.kind, g.what) for g in found}
    assert kinds == {("025_mug", "success", "residual"), ("011_banana", "wall_time", "policy"),
                     ("003_cracker_box", "failed", "parse")}  # fmt: skip
    assert not any(g.what == "scene" for g in found)  # a stage under min_stage_seconds is not compared
    assert ops.regressions(table, "n1", 10.0, 1.5, 5.0) == []  # the first night has nothing to compare with
    lenient = ops.regressions(table, "n2", success_drop_points=20.0, wall_time_factor=3.0, min_stage_seconds=5.0)
    assert {g.kind for g in lenient} == {"failed"}


def test_the_last_night_is_the_last_appended_even_within_one_second():
    same = "2026-12-21T02:00:00+00:00"
    table = pd.DataFrame([_row("n1", same, "025_mug", 1.0), _row("n2", same, "025_mug", 0.5)])
    found = ops.regressions(table, "n2", 10.0, 1.5, 5.0)
    assert [(g.object, g.before, g.now) for g in found] == [("025_mug", 1.0, 0.5)]
    assert ops.regressions(table, "n1", 10.0, 1.5, 5.0) == []


def test_plots_and_report(tmp_path):
    rows = [_row("n1", "2026-12-20T02:00:00+00:00", "025_mug", 1.0), _row("n2", "2026-12-21T02:00:00+00:00",
                                                                          "025_mug", 0.5)]  # fmt: skip
    table = pd.DataFrame(rows)
    found = ops.regressions(table, "n2", 10.0, 1.5, 5.0)
    plots = {"success": ops.plot_success(table, tmp_path / "s.png"),
             "wall": ops.plot_wall_time(table, "n2", tmp_path / "w.png")}  # fmt: skip
    assert all(p.stat().st_size > 5000 for p in plots.values())
    md = ops.markdown_report(table, "n2", found, plots)
    assert "| 025_mug | ok | 50.0 | 50.0 | - | -50.0 |" in md
    assert "## Regressions: 1" in md and "100.0% → 50.0%" in md and "s.png" in md


class _Hook(http.server.BaseHTTPRequestHandler):
    received: ClassVar[list] = []

    def do_POST(self):
        body = self.rfile.read(int(self.headers["Content-Length"]))
        _Hook.received.append(json.loads(body))
        self.send_response(204)
        self.end_headers()

    def log_message(self, *args):
        pass


@pytest.fixture()
def webhook():
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), _Hook)
    _Hook.received = []
    threading.Thread(target=server.serve_forever, daemon=True).start()
    yield f"http://127.0.0.1:{server.server_address[1]}/hook", _Hook.received
    server.shutdown()


def test_nightly_flow_flags_a_regression_and_calls_the_webhook(prefect_harness, home, monkeypatch, webhook):
    import flows.nightly as nightly
    from flows import object_runs

    url, received = webhook
    success = {"025_mug": 1.0}

    def fake_run(job):  # the per-object runs, recorded: their summaries without the stages' work
        if job["object_id"] == "011_banana":
            return _summary("011_banana", {"scene": 0.1}, failed="parse"), "stage parse failed: no hand found"
        return _summary(job["object_id"], {"scene": 0.1, "policy": 50.0}), None

    monkeypatch.setattr(object_runs, "in_process", fake_run)

    def fake_metrics(store, summary):
        if summary["object"] not in success:
            return {}
        return {"evaluate": {"residual.success_rate": success[summary["object"]]}}

    monkeypatch.setattr(object_runs, "report_metrics", fake_metrics)
    args = {"objects": ["025_mug", "011_banana"], "profile": "quick",
            "overrides": [f"nightly.webhook_url={url}", "nightly.success_drop_points=10"]}  # fmt: skip
    first = nightly.nightly_flow(**args)
    assert first["regressions"] == [] and first["failed"] == ["011_banana"] and received == []
    success["025_mug"] = 0.7
    state = nightly.nightly_flow(**args, return_state=True)
    assert state.is_failed()
    exc = state.result(raise_on_failure=False)
    assert isinstance(exc, nightly.NightlyRegressionError) and "025_mug: residual success 100.0% → 70.0%" in str(exc)
    assert len(received) == 1 and received[0]["regressions"][0]["object"] == "025_mug"
    table = ops.read_trend(home.root / "nightly" / "trend.parquet")
    assert len(table) == 4 and table["night"].nunique() == 2
    assert table[table["object"] == "011_banana"]["failed_stage"].tolist() == ["parse", "parse"]
    # the second night's report, as its error names it (two nights can start within one second,
    # so their folders' names do not sort by time)
    report = Path(str(exc).rsplit("(report: ", 1)[1].rstrip(")")).read_text()
    assert "## Regressions: 1" in report and "failed at parse" in report
    assert len(list((home.root / "nightly").glob("*/success.png"))) == 2
