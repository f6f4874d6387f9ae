"""`geff bench perception` returns one JSON-able object with the headline keys (tiny settings)."""

from __future__ import annotations

import json

HEADLINE = (
    "integrate_ms_320x240",
    "integrate_ms_640x480",
    "query_ms",
    "locate_ms",
    "frame_to_answer_s",
    "memory_mb_1000_frames",
    "zenoh_overhead_ms",
)


def test_bench_reports_the_headline_keys(text_encoder):
    from perception.bench import main

    result = main(["--frames", "2", "--memory-frames", "2", "--repeat", "1"])
    json.dumps(result)
    for key in HEADLINE:
        assert key in result and isinstance(result[key], float), key
    assert result["integrate_ms_320x240"] > 0 and result["memory_mb_1000_frames"] > 0
    assert result["memory_frames"] == 2 and result["map_points"] > 0
