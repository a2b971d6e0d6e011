"""``footfall-sim push-table`` on one cell: the bisection's bounds are what a play at those forces
gives (the survived force and a weaker one survive, the failing one falls within the window), and
they bracket what the low-level controller alone can take."""

from __future__ import annotations

import json

from footfall_sim.cli import main
from footfall_sim.play import PlayOptions, Push, play
from footfall_sim.push_table import TableOptions, cell, survives

ONSET = 4.0  # s: left single support of the forward walk


def test_one_cell_brackets_the_largest_push(forward_run):
    o = TableOptions(max_force=400.0, resolution=100.0, settle=2.0)
    c = cell(forward_run, o, ONSET, "+y")
    assert c.probes == 3 and c.failed is not None and c.failed - c.survived <= o.resolution, c
    assert 50.0 <= c.survived <= 300.0, c
    assert survives(forward_run, o, ONSET, "+y", 0.5 * c.survived), "a weaker push is survived too"
    fall = play(forward_run, PlayOptions(pushes=[Push(ONSET, 0.0, c.failed, o.duration)],
                                         duration=ONSET + o.duration + o.settle, write_outputs=False))
    assert not fall["walked"] and ONSET <= fall["fell_at"] <= ONSET + o.duration + o.settle, fall


def test_cli_writes_the_table_and_its_plot(forward_run, tmp_path):
    rc = main(["push-table", "--run-dir", str(forward_run), "--out", str(tmp_path), "--onsets", "1",
               "--first-onset", str(ONSET), "--direction=-x", "--max-force", "400", "--resolution", "200",
               "--settle", "2", "--jobs", "1", "--quiet"])
    assert rc == 0
    table = json.loads((tmp_path / "push_table.json").read_text())
    assert [c["direction"] for c in table["cells"]] == ["-x"]
    assert table["summary"]["-x"]["guaranteed"] == table["cells"][0]["survived"]
    assert (tmp_path / "push_table.png").stat().st_size > 10_000
    assert main(["push-table", "--run-dir", str(tmp_path), "--out", str(tmp_path)]) == 2, "no joints.csv: an error"
