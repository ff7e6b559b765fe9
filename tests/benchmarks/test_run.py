"""`gen2real bench --only`: a section runs alone; an unknown one is refused by name; the
two-flows-at-once section runs only when asked for, and a run of it that fails says why."""

import io

import pytest
from rich.console import Console

from benchmarks.run import OPT_IN, SECTIONS, run_benchmarks, selected_sections


def test_only_runs_the_named_section():
    buf = io.StringIO()
    out = run_benchmarks("quick", "025_mug", 1, Console(file=buf, width=200), only=("mcap",))
    assert set(out) == {"mcap"} and out["mcap"]["write_mbps"] > 0 and out["mcap"]["read_mbps"] > 0
    assert "MCAP throughput" in buf.getvalue() and "fully cached flow" not in buf.getvalue()


def test_an_unknown_section_is_refused():
    with pytest.raises(ValueError, match="perceptoin.*sections: " + ", ".join(SECTIONS)):
        run_benchmarks("quick", "025_mug", 1, Console(file=io.StringIO()), only=("perceptoin",))


def test_the_parallel_section_runs_only_when_named():
    assert "parallel" in OPT_IN and "parallel" in SECTIONS
    assert selected_sections() == ("flow", "mcap", "demo", "perception", "retarget", "piom", "control", "fanout",
                                   "rollout")  # fmt: skip
    assert selected_sections(("parallel",)) == ("parallel",)
    assert selected_sections(("perception", "mcap")) == ("mcap", "demo", "perception")  # in order, with its clip


def test_a_failing_parallel_run_reports_its_exit_and_output():
    from benchmarks.parallel import bench_parallel

    with pytest.raises(RuntimeError, match=r"(?s)benchmark run failed \(exit 2\).*999_no_such_object"):
        bench_parallel("999_no_such_object", timeout_s=300)
