"""`geff bench drivers` runs and reports its headline keys (figures are not asserted)."""

from __future__ import annotations

from drivers.bench import main


def test_bench_reports_headline_keys_briefly() -> None:
    result = main(["--duration", "0.3", "--samples", "50"])
    for key in ("b1_encode_us", "b1_decode_us", "loop_period_p99_ms", "loop_frames_lost", "loop_period_p50_ms"):
        assert key in result
    assert result["b1_encode_us"] > 0 and result["loop_cycles"] > 10
    assert result["loop_fault"] is None


def test_bench_runs_the_ordinary_baseline_and_the_realtime_loop_back_to_back() -> None:
    result = main(["--duration", "0.3", "--samples", "10", "--realtime", "50"])
    assert result["ordinary"]["cycles"] > 10 and result["ordinary"]["realtime"] is False
    # Where the machine permits SCHED_FIFO the second run used it; else it says why not.
    assert result["loop_realtime"] == (result["loop_realtime_refused"] is None)
    assert result["loop_cycles"] > 10 and result["loop_fault"] is None


def test_bench_with_realtime_off_runs_the_ordinary_loop_only() -> None:
    result = main(["--duration", "0.2", "--samples", "10", "--realtime", "0"])
    assert "ordinary" not in result and result["loop_realtime"] is False
