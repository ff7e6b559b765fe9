"""Jobs fanned out by flows/fanout.py: a domain failure skips its job, a busy server is retried,
anything else ends the run (a dataset must not quietly lose a sequence)."""

from __future__ import annotations

import httpx
import pytest

from flows import fanout
from gen2real.errors import Gen2RealError

CALLS: dict[str, int] = {}


def _job(job: dict) -> int:
    CALLS[job["name"]] = CALLS.get(job["name"], 0) + 1
    if job["name"] == "no-grasp":
        raise Gen2RealError("no grasp of the part")
    if job["name"] == "busy" and CALLS["busy"] < 3:
        request = httpx.Request("POST", "http://127.0.0.1/api/flow_runs/")
        raise httpx.HTTPStatusError("503", request=request, response=httpx.Response(503, request=request))
    if job["name"] == "bug":
        raise KeyError("x")
    return job["value"] * 2


def test_a_domain_failure_skips_its_job_and_a_busy_server_is_retried(monkeypatch):
    monkeypatch.setattr("time.sleep", lambda s: None)
    CALLS.clear()
    jobs = [{"name": "ok", "value": 1}, {"name": "no-grasp", "value": 2}, {"name": "busy", "value": 3}]
    done = fanout.run_jobs(_job, jobs, workers=1)
    assert [(j["name"], r, e) for j, r, e in done] == [
        ("ok", 2, None), ("no-grasp", None, "Gen2RealError: no grasp of the part"), ("busy", 6, None)]  # fmt: skip
    assert CALLS["busy"] == 3


def test_any_other_error_ends_the_run():
    with pytest.raises(KeyError):
        fanout.run_jobs(_job, [{"name": "bug", "value": 0}], workers=1)
