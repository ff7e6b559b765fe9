"""Table II's runs and report (`gen2real ablate`), without running the per-object flows."""

from __future__ import annotations

import json

import pandas as pd
import pytest

from flows.ablate import ROWS, SETTINGS, ablation_runs
from gen2real.config import load_config

pytestmark = pytest.mark.smoke


def test_each_distinct_override_set_runs_once_per_object_and_setting():
    runs = ablation_runs(["025_mug", "011_banana"], "default", ["evaluate.trials=10"], 0)
    # No Residual is scored on the full run: four distinct runs per object and setting
    assert len(runs) == 4 * 2 * len(SETTINGS)
    lift_off = [r for r in runs if r["setting"] == "lift_test_off"]
    assert all("control.anchor.search_candidates=0" in r["overrides"] for r in lift_off)
    assert all(r["overrides"][0] == "evaluate.trials=10" for r in runs)  # the user's overrides first
    assert {tuple(r["row_overrides"]) for r in runs} == {tuple(v[0]) for v in ROWS.values()}
    # only the full run (No Residual's too) trains the absolute policy; the others evaluate without it
    for r in runs:
        variants = [o for o in r["overrides"] if o.startswith("evaluate.variants=")]
        assert variants == ([] if not r["row_overrides"] else ["evaluate.variants=[residual, replay]"])
        assert load_config("default", r["overrides"]).evaluate.variants == (
            ("residual", "replay", "absolute") if not r["row_overrides"] else ("residual", "replay"))  # fmt: skip
    # variants the user set are theirs
    mine = ablation_runs(["025_mug"], "default", ["evaluate.variants=[residual]"], 0, ["default"])
    assert all(sum(o.startswith("evaluate.variants=") for o in r["overrides"]) == 1 for r in mine)


def test_one_setting_only_and_an_unknown_one():
    runs = ablation_runs(["025_mug"], "default", [], 0, ["lift_test_off"])
    assert len(runs) == 4 and {r["setting"] for r in runs} == {"lift_test_off"}
    with pytest.raises(ValueError, match="unknown Table II setting"):
        ablation_runs(["025_mug"], "default", [], 0, ["lift_test_of"])


def test_the_report_scores_each_row_on_its_variant(home):
    """From stored EvalReports (hand-made here): a row reads its variant's success rate, No
    Residual the full run's absolute policy; a run that failed leaves its cell empty."""
    from gen2real.store import ArtifactDraft
    from tasks.piom_report import ablation_report_task
    from tasks.runtime import Runtime

    runtime = Runtime.create(home)
    store = runtime.store()

    def evaluation(residual: float, absolute: float) -> str:
        metrics = {"residual.success_rate": residual, "absolute.success_rate": absolute}
        with ArtifactDraft(type="EvalReport", schema_version=1, stage="evaluate", stage_version="test",
                           backend="test", metrics=metrics, seed=0) as draft:  # fmt: skip
            draft.path("report.json").write_text(json.dumps(metrics))  # its content: its id
            return store.put(draft).ref.id

    results = [
        {"object_id": "025_mug", "setting": "lift_test_off", "row_overrides": [], "evaluate": evaluation(0.9, 0.5)},
        {
            "object_id": "025_mug",
            "setting": "lift_test_off",
            "row_overrides": ["piom.backend=off"],
            "evaluate": evaluation(0.2, 0.1),
        },
        {
            "object_id": "025_mug",
            "setting": "lift_test_off",
            "row_overrides": ["retarget.method=copy"],
            "evaluate": None,
            "error": "retarget failed",
        },
    ]
    rows = {k: [list(v[0]), v[1], v[2]] for k, v in ROWS.items()}
    ref = ablation_report_task.fn(results=results, rows=rows, runtime=runtime)
    m = store.manifest(ref.id)
    assert m.metrics["full.lift_test_off"] == pytest.approx(0.9)
    assert m.metrics["no_residual.lift_test_off"] == pytest.approx(0.5)
    assert m.metrics["no_piom.lift_test_off"] == pytest.approx(0.2)
    assert m.metrics["no_retargeting.lift_test_off"] is None
    md = store.local_path(ref.id, "table.md").read_text()
    assert "| Gen2Real (full) | 90.0% |" in md and "| No Retargeting | — |" in md
    frame = pd.read_parquet(store.local_path(ref.id, "table.parquet"))
    assert frame.loc[frame.row == "no_retargeting", "error"].iloc[0] == "retarget failed"
