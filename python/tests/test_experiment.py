"""Experiment: a shear advanced from Python on the crate's shear session. Advanced in pieces it
is one `shear` call byte for byte; `until` stops at the row its predicate first holds; a path
change (an unload–reload loop) is a new stage of the same run."""

import json

import numpy as np
import pytest

import triax
from conftest import CPU1, PAPER, SAMPLE1000, ctc_args, interrupted_child


def experiment(out, strain, **kw):
    return triax.Experiment(
        triax.Sample.load(SAMPLE1000), triax.Config(PAPER), path="ctc", out=out,
        engine=CPU1, shear__max_axial_strain=strain, **kw,
    )


def test_an_experiment_in_ten_pieces_is_one_shear_byte_for_byte(tmp_path):
    # 22 500 steps: the pieces cross the restart boundary at 20 000.
    strain = 0.0045
    one = triax.shear(
        triax.Sample.load(SAMPLE1000), triax.Config(PAPER), path="ctc", out=tmp_path / "one",
        engine=CPU1, shear__max_axial_strain=strain,
    )
    e = experiment(tmp_path / "pieces", strain)
    for k in range(9):
        rows = e.advance(strain=strain / 10)
        assert rows and rows[-1].eps1 >= (k + 1) * strain / 10 - 1e-12
    e.advance()  # the tenth piece: to the run's end
    run = e.finish()
    for f in ["series.csv", "identity.json", "config.toml"]:
        assert (tmp_path / "pieces" / f).read_bytes() == (tmp_path / "one" / f).read_bytes(), f
    assert run.outcome == "ok" and run.summary["peak"] == one.summary["peak"]
    # The rows handed to Python are the series' rows after the first (di aside: it needs the
    # rows ahead).
    df = one.series
    assert len(e.rows) == len(df) - 1
    for col in ["step", "eps1", "s1", "s3", "epsv", "q", "q_over_p"]:
        assert np.array_equal(e.series[col].to_numpy(), df[col].to_numpy()[1:]), col


def test_until_stops_at_the_first_row_its_predicate_holds(tmp_path):
    e = experiment(tmp_path / "until", 0.01)
    rows = e.until(lambda row: row.q_over_p > 0.8)
    assert rows[-1].q_over_p > 0.8
    assert all(r.q_over_p <= 0.8 for r in rows[:-1])
    assert 0 < rows[-1].eps1 < 0.01
    e.finish()


def test_an_unload_reload_loop_is_three_stages_of_one_run(tmp_path):
    e = experiment(tmp_path / "loop", 0.01)
    up = e.until(lambda row: row.q_over_p > 0.9)
    peak_q = up[-1].q
    e.set_path("cte")  # unload: ε1 falls, the lateral stress stays at the confining pressure
    down = e.until(lambda row: row.q < 0.2 * peak_q)
    e.set_path("ctc")
    again = e.advance(strain=0.002)
    run = e.finish()
    assert run.outcome == "ok"
    assert {r.stage for r in up} == {1} and {r.stage for r in down} == {2}
    assert {r.stage for r in again} == {3}
    # Unloading: ε1 falls and q with it, at the confining pressure; reloading: both rise again.
    assert down[-1].eps1 < up[-1].eps1 and down[-1].q < 0.2 * peak_q
    assert np.allclose([r.s3 for r in down], 100e3, rtol=0.05)
    assert again[-1].eps1 > down[-1].eps1 and again[-1].q > down[-1].q
    # The run directory has every row, each stage labelled.
    df = run.series
    assert list(df.stage.unique()) == [1, 2, 3]
    assert len(df) == 1 + len(e.rows)


def test_a_snapshot_is_the_particles_now(tmp_path):
    e = experiment(tmp_path / "snap", 0.002)
    e.advance(strain=0.001)
    s = e.snapshot()
    start = triax.Sample.load(SAMPLE1000)
    assert s["positions"].shape == (1000, 3) and s["radii"].shape == (1000,)
    assert np.array_equal(s["radii"], start.radii)
    assert s["contacts"].shape[1] == 2 and len(s["contacts"]) == len(s["tangential_forces"])
    # Compressed along x1 by about 0.1 %: the cell is shorter there than the sample's.
    assert s["cell"][0] == pytest.approx(start.cell[0] * (1 - 0.001), rel=2e-4)
    assert not np.array_equal(s["positions"], start.positions)
    e.finish()


def test_bad_paths_and_rates_are_config_errors(tmp_path):
    e = experiment(tmp_path / "bad", 0.002)
    with pytest.raises(triax.ConfigError, match="stress path"):
        e.set_path("ctx")
    with pytest.raises(triax.ConfigError, match="positive"):
        e.set_path("cte", rate=-1e-7)
    with pytest.raises(triax.ConfigError, match="positive fraction"):
        e.advance(strain=-0.001)
    assert e.rows == []
    e.finish()
    # Another run into its directory (here: the run to a larger strain, which only the CLI's
    # --extend continues) is refused as `triax shear` refuses it, with the remedies Python has
    # (not --extend, which it cannot pass), nothing changed.
    before = (tmp_path / "bad" / "identity.json").read_bytes()
    with pytest.raises(triax.ConfigError, match="shear.max_axial_strain.*--overwrite") as refused:
        experiment(tmp_path / "bad", 0.003)
    assert "--extend continues it" not in str(refused.value)
    assert (tmp_path / "bad" / "identity.json").read_bytes() == before
    assert json.loads((tmp_path / "bad" / "summary.json").read_text())["status"] == "ok"
    experiment(tmp_path / "bad", 0.003, overwrite=True).finish()
    assert (tmp_path / "bad" / "identity.json").read_bytes() != before


def test_rows_fields_are_the_series_columns_then_the_invariants():
    # Row's fields are written out for editors: a column added to the series schema
    # (src/records/row.rs) must be added there too, in its place.
    assert list(triax.Row._fields) == list(triax._triax.COLUMNS) + triax._INVARIANTS


def test_checkpoint_stops_at_a_boundary_and_shear_resume_gives_the_one_shot_bits(tmp_path):
    strain = 0.0045  # 22 500 steps; the boundary at 20 000
    cfg = triax.Config(PAPER)
    sample = triax.Sample.load(SAMPLE1000)
    kw = dict(path="ctc", engine=CPU1, shear__max_axial_strain=strain)
    e = experiment(tmp_path / "cut", strain)
    e.advance(strain=0.001)
    run = e.checkpoint()
    assert run.outcome == "interrupted"
    assert (tmp_path / "cut" / "shear.checkpoint").exists()
    assert run.series.step.iloc[-1] <= 20_000
    done = triax.shear(sample, cfg, out=tmp_path / "cut", resume=True, **kw)
    one = triax.shear(sample, cfg, out=tmp_path / "one", **kw)
    assert done.outcome == "ok"
    assert (tmp_path / "cut" / "series.csv").read_bytes() == (tmp_path / "one" / "series.csv").read_bytes()


def test_a_run_whose_path_changed_checkpoints_and_resumes_along_its_new_path(tmp_path):
    strain = 0.0045  # 22 500 steps; the boundary at 20 000, in the second leg

    def staged(out):
        e = experiment(out, strain)
        e.advance(strain=0.0005)
        e.set_path("tc-p")
        return e

    run = staged(tmp_path / "cut").checkpoint()
    assert run.outcome == "interrupted"
    assert run.series.stage.iloc[-1] == 2
    kw = dict(path="ctc", engine=CPU1, shear__max_axial_strain=strain)
    done = triax.shear(triax.Sample.load(SAMPLE1000), triax.Config(PAPER), out=tmp_path / "cut", resume=True, **kw)
    whole = staged(tmp_path / "whole")
    whole.advance()
    assert whole.finish().outcome == "ok"
    assert done.outcome == "ok"
    assert done.series.stage.iloc[-1] == 2
    # Resumed along tc-p, not its first path: the same rows as the run never stopped.
    assert (tmp_path / "cut" / "series.csv").read_bytes() == (tmp_path / "whole" / "series.csv").read_bytes()


ADVANCE_AND_WAIT = """
import sys, triax
ticked = []
def tick(run, phase, fraction, step, detail):
    # The first progress tick comes from inside advance(): the stop handler is on.
    if phase and not ticked:
        ticked.append(1)
        print("ticking", file=sys.stderr, flush=True)
triax._triax.progress_to(tick)
e = triax.Experiment(triax.Sample.load(sys.argv[1]), triax.Config(sys.argv[2]), path="ctc",
                     out=sys.argv[3], engine=triax.Engine("cpu", threads=1),
                     shear__max_axial_strain=0.0045)
try:
    e.advance()
except triax.Interrupted:
    print("Interrupted", file=sys.stderr, flush=True)
    sys.exit(5)
"""


def test_sigint_in_advance_checkpoints_and_cli_resume_gives_the_one_shot_bits(cli, tmp_path):
    out = tmp_path / "cut"
    code, log = interrupted_child(ADVANCE_AND_WAIT, out, lambda line: line.startswith("ticking"))
    assert code == 5, log
    assert (out / "shear.checkpoint").exists()
    assert triax.read_run(out).outcome == "interrupted"
    cli(*ctc_args(out, 0.0045), "--resume")
    cli(*ctc_args(tmp_path / "whole", 0.0045))
    assert (out / "series.csv").read_bytes() == (tmp_path / "whole" / "series.csv").read_bytes()
