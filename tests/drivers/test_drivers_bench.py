"""`geff bench drivers` runs and reports its headline keys (figures are not asserted)."""

from __future__ import annotations

from drivers.bench import main


def test_bench_reports_headline_keys_briefly() -> None:
    result = main(["--duration", "0.3", "--samples", "50"])
    for key in ("b1_encode_us", "b1_decode_us", "loop_period_p99_ms", "loop_frames_lost", "loop_period_p50_ms"):
        assert key in result
    assert result["b1_encode_us"] > 0 and result["loop_cycles"] > 10
    assert result["loop_fault"] is None
