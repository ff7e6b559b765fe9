"""`gen2real bench --only`: a section runs alone; an unknown one is refused by name."""

import io

import pytest
from rich.console import Console

from benchmarks.run import SECTIONS, run_benchmarks


def test_only_runs_the_named_section():
    buf = io.StringIO()
    out = run_benchmarks("quick", "025_mug", 1, Console(file=buf, width=200), only=("mcap",))
    assert set(out) == {"mcap"} and out["mcap"]["write_mbps"] > 0 and out["mcap"]["read_mbps"] > 0
    assert "MCAP throughput" in buf.getvalue() and "fully cached flow" not in buf.getvalue()


def test_an_unknown_section_is_refused():
    with pytest.raises(ValueError, match="perceptoin.*sections: " + ", ".join(SECTIONS)):
        run_benchmarks("quick", "025_mug", 1, Console(file=io.StringIO()), only=("perceptoin",))
