"""``flow bench --end-to-end``'s large-run row, on a small curve: what it reports adds up."""

from __future__ import annotations

from flow import bench_e2e


def test_the_large_run_row_reports_the_stepping_of_the_process_and_of_the_run() -> None:
    row = bench_e2e.large(points=3000, steps=5, repeat=2)
    assert row["snapshots"] == 2 and row["points"] == 3000 and row["steps"] == 5
    # run.json's loop_time is a part of the whole process; timed in process, a part of the run.
    assert 0.0 < row["process_loop_s"] < row["process_s"]
    assert row["process_loop_share"] == row["process_loop_s"] / row["process_s"]
    assert 0.0 < row["loop_s"] < row["run_s"] and 0.0 < row["loop_share"] < 1.0
    assert 0.0 < row["first_step_s"] < row["process_s"]
    assert len(row["processes_s"]) == 2 and row["process_s"] == min(row["processes_s"])
    line = bench_e2e.report({"fig4a": {"runs": {}, "ratio": 1.0, "per_snapshot_ms": 0.5},
                             "large": row, "ellipse": []}).splitlines()[2]
    assert line.startswith("circle of 3000 points, 5 steps, 2 snapshots: ")
    assert "% of the process, " in line and "% of the run in process" in line
    assert line.endswith(f"the fastest of {row['processes_s'][0]:.2f}, "
                         f"{row['processes_s'][1]:.2f} s")
