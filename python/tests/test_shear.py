"""shear/read_run against the CLI: the same run directory for the same inputs; the GIL released
while the engine runs; Ctrl-C checkpoints and the CLI's --resume continues to the same bits."""

import json
import os
import sys
import threading
import time

import numpy as np
import pytest

import triax
from conftest import CPU1, PAPER, SAMPLE1000, ctc_args, interrupted_child


def python_ctc(out, strain, **kw):
    return triax.shear(
        triax.Sample.load(SAMPLE1000), triax.Config(PAPER), path="ctc", out=out,
        engine=CPU1, shear__max_axial_strain=strain, **kw,
    )


def test_a_ctc_to_1_percent_is_the_clis_byte_for_byte(cli, tmp_path):
    cli(*ctc_args(tmp_path / "cli", 0.01))
    run = python_ctc(tmp_path / "py", 0.01)
    for f in ["series.csv", "config.toml", "identity.json"]:
        assert (tmp_path / "py" / f).read_bytes() == (tmp_path / "cli" / f).read_bytes(), f
    assert run.outcome == "ok"
    cli_summary = json.loads((tmp_path / "cli" / "summary.json").read_text())
    assert run.summary["peak"] == cli_summary["peak"]
    # The series as read from the CLI's directory is the same table, with p, q and q/p added.
    df, again = run.series, triax.read_run(tmp_path / "cli").series
    assert df.equals(again)
    assert df.attrs["units"]["s1"] == "Pa" and df.attrs["units"]["q"] == "Pa"
    # CTC: σ2 = σ3 = 100 kPa up to the servo's deviation, so q ≈ σ1 − σ3; the peak row's
    # invariants are the summary's.
    assert np.allclose(df.q, df.s1 - df.s3, rtol=0, atol=2e3)
    peak = df.loc[df.ratio.idxmax()]
    assert peak.q == pytest.approx(run.summary["peak"]["q"], rel=1e-12)
    assert peak.phi_deg == pytest.approx(run.summary["peak"]["phi_deg"], rel=1e-12)
    assert np.allclose(df.p, (df.s1 + df.s2 + df.s3) / 3)
    assert np.allclose(df.q_over_p, df.q / df.p)
    # Rowe's D = 1 − dεv/dε1 = 1 + DI, NaN where DI is (the rows at the ends).
    assert np.allclose(df.dilatancy_rate, 1 + df.di, equal_nan=True)
    assert df.dilatancy_rate.notna().sum() > len(df) // 2
    assert df.eps1.iloc[-1] == pytest.approx(0.01, rel=0.02)
    # Compression: q grows from the isotropic start.
    assert df.q.iloc[-1] > df.q.iloc[0]


def test_a_sample_gives_its_state_as_arrays():
    s = triax.Sample.load(SAMPLE1000)
    assert s.N == 1000
    assert s.positions.shape == (1000, 3) and s.radii.shape == (1000,)
    assert s.velocities.shape == (1000, 3)
    assert s.contacts.shape[1] == 2 and s.contacts.shape[0] == s.tangential_forces.shape[0]
    assert np.all(s.contacts[:, 0] < s.contacts[:, 1])
    assert np.all((s.positions >= 0) & (s.positions <= s.cell))
    assert 0.3 < s.e0 < 1.5
    assert s.CN0 == pytest.approx(2 * len(s.contacts) / 1000, rel=0.2)
    assert s.sidecar is not None


def test_the_gil_is_released_while_the_engine_runs(tmp_path):
    counts = []
    done = threading.Event()

    def count():
        n = 0
        while not done.is_set():
            n += 1
            if n % 1000 == 0:
                counts.append(n)
                time.sleep(0)

    t = threading.Thread(target=count)
    t.start()
    try:
        before = len(counts)
        python_ctc(tmp_path / "gil", 0.002)
        during = len(counts) - before
    finally:
        done.set()
        t.join()
    # With the GIL held for the whole run the counter could only advance at its switch points
    # before and after; released, it counts throughout.
    assert during > 100, during


RUN_AND_WAIT = """
import sys, triax
try:
    triax.shear(triax.Sample.load(sys.argv[1]), triax.Config(sys.argv[2]), path="ctc",
                out=sys.argv[3], engine=triax.Engine("cpu", threads=1),
                shear__max_axial_strain=0.02)
except KeyboardInterrupt as e:
    print("KeyboardInterrupt", type(e).__name__, file=sys.stderr, flush=True)
    sys.exit(5 if isinstance(e, triax.Interrupted) else 1)
"""


def test_sigint_checkpoints_and_cli_resume_gives_the_uninterrupted_bits(cli, tmp_path):
    out = tmp_path / "cut"
    # Sent on the run's log line that it is stepping.
    code, log = interrupted_child(RUN_AND_WAIT, out, lambda line: "spheres on cpu" in line)
    assert code == 5, log
    assert "KeyboardInterrupt Interrupted" in log
    assert (out / "shear.checkpoint").exists()
    assert triax.read_run(out).outcome == "interrupted"
    cli(*ctc_args(out, 0.02), "--resume")
    cli(*ctc_args(tmp_path / "whole", 0.02))
    assert (out / "series.csv").read_bytes() == (tmp_path / "whole" / "series.csv").read_bytes()
    assert triax.read_run(out).outcome == "ok"


def test_an_unknown_override_is_a_config_error_before_any_output(tmp_path):
    with pytest.raises(triax.ConfigError, match="did you mean"):
        python_ctc(tmp_path / "bad", 0.001, shear__max_axial_strian=0.1)
    assert not (tmp_path / "bad").exists()


def test_an_unknown_path_is_a_config_error(tmp_path):
    with pytest.raises(triax.ConfigError, match="stress path"):
        triax.shear(SAMPLE1000, path="ctx", out=tmp_path / "x", engine=CPU1)


#: A K0 compression to 0.1 %: a program, whose one stage names its path.
K0_PROGRAM = '[shear]\noutput_interval = 0.0002\n\n[program]\nbuiltin = "k0"\nstrain = 0.001\n'


def test_a_program_shears_without_a_path_as_the_cli_does(cli, tmp_path):
    cfg = tmp_path / "k0.toml"
    cfg.write_text(K0_PROGRAM)
    run = triax.shear(SAMPLE1000, triax.Config(cfg), out=tmp_path / "py", engine=CPU1)
    assert run.outcome == "ok"
    cli("shear", "--config", cfg, "--sample", SAMPLE1000, "--out", tmp_path / "cli",
        "--backend", "cpu", "--threads", "1")
    for f in ("series.csv", "identity.json"):
        assert (tmp_path / "py" / f).read_bytes() == (tmp_path / "cli" / f).read_bytes(), f
    # Both, or neither: the CLI's refusals, naming the argument.
    with pytest.raises(triax.ConfigError, match="its stages name their paths; leave out path"):
        triax.shear(SAMPLE1000, triax.Config(cfg), path="ctc", out=tmp_path / "both", engine=CPU1)
    with pytest.raises(triax.ConfigError, match="path is required .* unless the config has a"):
        triax.shear(SAMPLE1000, triax.Config(PAPER), out=tmp_path / "neither", engine=CPU1)
    assert not (tmp_path / "both").exists() and not (tmp_path / "neither").exists()


def test_the_engine_is_one_argument_or_its_old_keywords_not_both(tmp_path):
    # Each call took backend/threads/adapter/gpu_precision before Engine; both at once is
    # ambiguous, and a keyword neither a config key nor an engine field is prepare's TypeError.
    with pytest.raises(TypeError, match="not both"):
        python_ctc(tmp_path / "both", 0.001, backend="gpu")
    with pytest.raises(TypeError, match="unexpected keyword arguments: bakend"):
        triax.prepare(out=tmp_path / "p", bakend="cpu")
    assert not (tmp_path / "both").exists() and not (tmp_path / "p").exists()
    assert triax.Engine("cpu", threads="2").threads == 2
    # The old keywords alone are still that engine (the examples pass engine= now).
    assert triax._engine(None, {"backend": "cpu", "threads": 1}) == CPU1


def test_prepare_writes_the_clis_sample_and_save_load_keeps_it(cli, tmp_path):
    small = ["--set", "sample.particles=200"]
    cli("prepare", "--out", tmp_path / "cli.bin", "--backend", "cpu", "--threads", "1", *small)
    cfg = triax.Config()
    cfg["sample.particles"] = 200
    s = triax.prepare(cfg, out=tmp_path / "py", engine=CPU1)
    assert s.file == tmp_path / "py" / "sample.bin"
    assert s.file.read_bytes() == (tmp_path / "cli.bin").read_bytes()
    assert s.N == 200
    # The sidecar's e0 is the cell's void ratio; its cn0 the contacts' 2M/N.
    solid = np.sum(4 / 3 * np.pi * s.radii**3)
    assert s.e0 == pytest.approx(np.prod(s.cell) / solid - 1, rel=1e-9)
    assert s.CN0 == pytest.approx(2 * len(s.contacts) / s.N, abs=0.01)
    copy = s.save(tmp_path / "copy" / "s.bin")
    assert copy.file.read_bytes() == s.file.read_bytes()
    assert copy.sidecar == s.sidecar
    assert np.array_equal(copy.positions, s.positions)


def test_every_series_column_has_a_unit():
    # A column added to the series schema (src/records/row.rs) must get its unit here too.
    added = {"p", "q", "q_over_p", "eps_q", "phi_deg", "lode_deg", "dilatancy_rate"}
    assert set(triax._triax.COLUMNS) | added == set(triax.UNITS)
