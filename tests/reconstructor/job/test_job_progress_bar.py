from __future__ import annotations

import io

from g4splat.job import progress_bar as cli_progress
from g4splat.job.progress_bar import TqdmProgress


def test_without_a_terminal_each_stage_leaves_one_line(monkeypatch):
    stream = io.StringIO()
    sink = TqdmProgress(stream)
    sink.stage_started("poses", 0, 2)
    sink.stage_progress("poses", 0.5, "half")
    sink.stage_finished("poses", 1.25, skipped=False)
    sink.stage_started("train", 1, 2)
    sink.stage_finished("train", 0.0, skipped=True)
    lines = stream.getvalue().splitlines()
    assert lines == [
        f"{'[1/2] poses':<22} done in 1.2 s",
        f"{'[2/2] train':<22} done earlier, skipped",
    ]


def test_slow_stages_log_every_tenth(monkeypatch):
    monkeypatch.setattr(cli_progress, "_QUIET_SECONDS", 0.0)
    stream = io.StringIO()
    sink = TqdmProgress(stream)
    sink.stage_started("train", 0, 1)
    for i in range(1, 40):
        sink.stage_progress("train", i / 40, f"iteration {i}")
    lines = stream.getvalue().splitlines()
    assert len(lines) == 9 and lines[0].endswith("10% iteration 4") and lines[-1].endswith("90% iteration 36")
