"""The held-out sweep: why trials failed, a row per run (a failed run says where), the table and
plot, the object sets, and the flow's wiring with the per-object runs replaced by recorded summaries."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest

from gen2real.ops import sweep as ops

THRESHOLDS = {"rotation_deg": 30.0, "translation_m": 0.03, "joint_position_m": 0.08, "fingertip_position_m": 0.06}


def _trials(variant: str, rows: list[tuple[bool, float, float]]) -> pd.DataFrame:
    """Trials of ``variant``: (success, worst rotation deg, worst translation m); joints and tips pass."""
    return pd.DataFrame(
        {
            "variant": variant,
            "strength": "default",
            "success": [r[0] for r in rows],
            "max_rotation_deg": [r[1] for r in rows],
            "max_translation_m": [r[2] for r in rows],
            "max_joint_position_m": 0.01,
            "max_fingertip_position_m": 0.01,
            "diverged": False,
        }
    )


def test_failure_causes_count_each_broken_criterion_at_the_default_strength():
    df = pd.concat(
        [
            _trials("residual", [(True, 5.0, 0.01), (False, 40.0, 0.01), (False, 40.0, 0.05), (False, 5.0, 0.05)]),
            _trials("replay", [(False, 5.0, 0.09)] * 3),
        ]
    )
    strong = _trials("residual", [(False, 90.0, 0.2)] * 5).assign(strength="strong")
    causes = ops.failure_causes(pd.concat([df, strong]), THRESHOLDS)
    assert causes["residual"] == {
        "trials": 4,
        "failed": 3,
        "causes": {"rotation": 2, "translation": 2, "joint_position": 0, "fingertip_position": 0, "diverged": 0},
    }
    assert causes["replay"]["causes"]["translation"] == 3 and causes["replay"]["failed"] == 3


def _summary(obj: str, failed: str | None = None) -> dict:
    stages = [{"name": "scene", "state": "Completed", "artifact_id": "s" * 64, "seconds": 2.0}]
    if failed:
        stages.append({"name": failed, "state": "Failed", "artifact_id": None, "seconds": 1.0})
    else:
        stages.append({"name": "evaluate", "state": "Completed", "artifact_id": "e" * 64, "seconds": 30.0})
    return {"object": obj, "stages": stages, "seconds": 600.0,
            "strategy": {"name": "rim_pinch", "part": "rim", "grasp_type": "pinch"}}  # fmt: skip


EVAL = {"evaluate": {"residual.success_rate": 0.75, "replay.success_rate": 0.4, "residual.success_rate@strong": 0.5,
                     "residual.contact_on_part": 0.9}}  # fmt: skip


def test_a_row_says_what_succeeded_and_why_the_rest_failed():
    causes = {"residual": {"trials": 4, "failed": 1, "causes": {"rotation": 0, "translation": 1}}}
    ok = ops.sweep_row("024_bowl", None, "default", _summary("024_bowl"), None, EVAL, causes)
    assert ok["state"] == "ok" and ok["failed_stage"] is None and ok["strategy"] == "rim_pinch"
    assert ok["success.residual"] == 0.75 and ok["success.residual@strong"] == 0.5
    assert ok["contact_on_part.residual"] == 0.9
    assert ok["failed.residual"] == 1 and ok["failed_by.residual"] == "translation"
    assert ok["seconds"] == 600.0 and ok["seconds.evaluate"] == 30.0
    bad = ops.sweep_row("040_large_marker", None, "default", _summary("040_large_marker", failed="video"),
                        "stage video failed: no grasp", {}, {})  # fmt: skip
    assert bad["state"] == "failed" and bad["failed_stage"] == "video" and bad["success.residual"] is None
    gone = ops.sweep_row("013_apple", None, "default", None, "KeyError: x", {}, {})
    assert gone["failed_stage"] == "run"
    table = ops.markdown_table([ok, bad, gone])
    assert "| 024_bowl | rim_pinch | 75.0 % | 40.0 % | 90.0 % | residual: translation |" in table
    assert "| 040_large_marker | rim_pinch | — | — | — | video |" in table
    assert "| **mean** |  | 25.0 % | 13.3 % |" in table  # a failed run counts 0
    assert "| object | residual @ strong |" in table and "| 024_bowl | 50.0 % |" in table  # per strength
    assert "| **mean** | 16.7 % |" in table
    assert "@" not in ops.markdown_table([gone])  # evaluated at the default strength alone: no such table


def test_the_plot_is_written(tmp_path):
    rows = [{"object": "024_bowl", "success.residual": 0.9, "success.replay": 0.5}, {"object": "013_apple"}]
    path = ops.plot_success(rows, tmp_path / "s" / "success.png")
    assert path.stat().st_size > 1000


def test_named_object_sets(catalog):
    ten = catalog.object_set("non-paper-10")
    assert len(ten) == len(set(ten)) == 10 and not set(ten) & set(catalog.paper_objects)
    assert catalog.object_set("paper-6") == catalog.paper_objects
    from gen2real.errors import UnknownObjectError

    with pytest.raises(UnknownObjectError, match="unknown object set 'non-paper-11'; the sets are non-paper-10"):
        catalog.object_set("non-paper-11")


def test_the_sweep_flow_makes_a_row_per_object_even_when_one_fails(prefect_harness, home, monkeypatch):
    import flows.sweep as sweep
    from flows import object_runs
    from gen2real.home import Home

    seen, partial = [], []

    def fake_run(job):
        seen.append((job["object_id"], job["instruction"], job["overrides"], job["until"]))
        if job["object_id"] == "040_large_marker":  # the first object's row is on disk before the second runs
            partial.extend(p.read_text() for p in (Home.from_env().root / "sweeps").glob("*/report.md"))
            return _summary(job["object_id"], failed="video"), "stage video failed: no grasp"
        return _summary(job["object_id"]), None

    monkeypatch.setattr(object_runs, "in_process", fake_run)
    monkeypatch.setattr(object_runs, "report_metrics", lambda store, s: EVAL if s and len(s["stages"]) == 2 and
                        s["stages"][1]["name"] == "evaluate" else {})  # fmt: skip
    monkeypatch.setattr(sweep, "_causes", lambda store, s, thresholds: {})
    doc = sweep.sweep_flow(objects=["024_bowl", "040_large_marker"], instruction="pick it up", profile="quick",
                           overrides=["evaluate.trials=4"])  # fmt: skip
    assert seen == [("024_bowl", "pick it up", ["evaluate.trials=4"], "evaluate"),
                    ("040_large_marker", "pick it up", ["evaluate.trials=4"], "evaluate")]  # fmt: skip
    assert doc["failed"] == ["040_large_marker"] and doc["mean_residual_success"] == 0.375
    rows = pd.read_parquet(doc["rows"])
    assert rows["object"].tolist() == ["024_bowl", "040_large_marker"]
    assert rows["failed_stage"].tolist()[1] == "video"
    assert len(partial) == 1 and "1 of 2 objects done" in partial[0] and "| 024_bowl |" in partial[0]
    assert "040_large_marker" not in partial[0]
    report = Path(doc["report"]).read_text()
    assert "instruction 'pick it up'" in report and "| 040_large_marker |" in report
    assert "still running" not in report
    assert (Path(doc["report"]).parent / "success.png").exists()


def test_the_causes_are_read_from_the_runs_stored_evaluation(home):
    """``flows.sweep._causes``: the evaluate stage's stored trials give the causes; a run without
    an evaluation, or whose report cannot be read, gives none (and does not fail the sweep)."""
    from flows.sweep import _causes
    from gen2real.store import ArtifactDraft
    from tasks.runtime import Runtime

    store = Runtime.create(home).store()
    with ArtifactDraft(type="EvalReport", schema_version=1, stage="evaluate", stage_version="test", backend="test",
                       seed=0) as draft:  # fmt: skip
        _trials("residual", [(True, 5.0, 0.01), (False, 45.0, 0.01)]).to_parquet(draft.path("trials.parquet"))
        ev = store.put(draft).ref.id
    summary = {"stages": [{"name": "evaluate", "state": "Completed", "artifact_id": ev}]}
    assert _causes(store, summary, THRESHOLDS)["residual"]["causes"]["rotation"] == 1
    assert _causes(store, {"stages": [{"name": "video", "state": "Failed", "artifact_id": None}]}, THRESHOLDS) == {}
    assert _causes(store, {"stages": [{"name": "evaluate", "artifact_id": "f" * 64}]}, THRESHOLDS) == {}
    assert _causes(store, None, THRESHOLDS) == {}


def test_the_language_suite_reads_each_instruction_as_the_part_it_asks_for(catalog):
    """``language-12``: the mug's and drill's two parts, and two instructions on each of four
    objects outside the paper's six; every instruction is read as its part (the runs then measure
    where the fingertips land)."""
    from gen2real.demo.language import StrategyBook
    from gen2real.errors import UnknownObjectError

    runs = catalog.suite("language-12")
    assert len(runs) == len(set(runs)) == 12
    outside = {o for o, _, _ in runs} - set(catalog.paper_objects)
    assert len(outside) == 4 and {o for o, _, _ in runs} - outside == {"025_mug", "035_power_drill"}
    book = StrategyBook()
    read = [(o, book.choose(o, instruction).part.name) for o, instruction, _ in runs]
    assert read == [(o, part) for o, _, part in runs]
    with pytest.raises(UnknownObjectError, match="unknown suite 'language-13'; the suites are language-12"):
        catalog.suite("language-13")


def test_a_suite_row_says_whether_its_instruction_was_read_as_asked():
    ev = {"evaluate": {**EVAL["evaluate"], "replay.contact_on_part": 0.5}}
    ok = ops.sweep_row("024_bowl", "pinch the rim", "default", _summary("024_bowl"), None, ev, {}, asked_part="rim")
    other = ops.sweep_row("024_bowl", "hold the body", "default", _summary("024_bowl"), None, ev, {},
                          asked_part="body")  # fmt: skip
    assert ok["as_asked"] is True and other["as_asked"] is False and ok["instruction"] == "pinch the rim"
    table = ops.markdown_table([ok, other])
    assert "| object | instruction | asked | strategy | residual | replay | contacts on part (residual) | " \
           "contacts on part (replay) |" in table  # fmt: skip
    assert "| 024_bowl | pinch the rim | rim | rim_pinch | 75.0 % | 40.0 % | 90.0 % | 50.0 % |" in table
    assert "| 024_bowl | hold the body | body (read as another part) | rim_pinch |" in table
    assert "| **mean** |  |  |  | 75.0 % | 40.0 % | 90.0 % | 50.0 % |" in table
    assert "instruction" not in ops.markdown_table([ops.sweep_row("024_bowl", None, "default", _summary("024_bowl"),
                                                                  None, ev, {})])  # fmt: skip


def test_a_suite_sweep_gives_each_run_its_own_instruction(prefect_harness, home, monkeypatch):
    import flows.sweep as sweep
    from flows import object_runs

    seen = []

    def fake_run(job):
        seen.append((job["object_id"], job["instruction"]))
        return _summary(job["object_id"]), None

    monkeypatch.setattr(object_runs, "in_process", fake_run)
    monkeypatch.setattr(object_runs, "report_metrics", lambda store, s: EVAL)
    monkeypatch.setattr(sweep, "_causes", lambda store, s, thresholds: {})
    doc = sweep.sweep_flow(objects=["024_bowl", "024_bowl"], instructions=["pinch the rim", "hold the body"],
                           asked_parts=["rim", "body"], profile="quick")  # fmt: skip
    assert seen == [("024_bowl", "pinch the rim"), ("024_bowl", "hold the body")]
    rows = pd.read_parquet(doc["rows"])
    assert rows["as_asked"].tolist() == [True, False] and rows["asked_part"].tolist() == ["rim", "body"]
    assert "instruction one per run" in Path(doc["report"]).read_text()
    with pytest.raises(ValueError, match="2 objects, 1 instructions"):
        sweep.sweep_flow.fn(objects=["024_bowl", "013_apple"], instructions=["pinch the rim"], profile="quick")
