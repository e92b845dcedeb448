"""study/read_study and paper: the CLI's study runner and paper job, called from Python, and
study.csv read back with one typed column per varied key."""

import json

import numpy as np
import pandas as pd
import pytest

import triax
from conftest import CPU1, SAMPLE1000, cli_binary

STUDY = """
name = "tiny"
sample = "{sample}"
readings = []
[grid]
"shear.confining_pressure" = [100e3, 120e3]
"""


def test_a_study_of_two_runs_gives_one_typed_column_per_varied_key(tmp_path):
    file = tmp_path / "tiny.toml"
    file.write_text(STUDY.format(sample=SAMPLE1000))
    out = tmp_path / "study"
    df = triax.study(
        file, out=out, exe=cli_binary(), jobs=2, engine=CPU1,
        shear__max_axial_strain=0.002,
    )
    assert list(df.status) == ["ok", "ok"]
    # The varied key is a column of its own, a float in Pa, beside the overrides.
    cols = list(df.columns)
    assert cols[cols.index("overrides") + 1] == "shear.confining_pressure"
    assert df["shear.confining_pressure"].dtype == np.float64
    assert list(df["shear.confining_pressure"]) == [100e3, 120e3]
    assert df.attrs["units"]["shear.confining_pressure"] == "Pa"
    assert df.attrs["units"]["phi_peak_deg"] == "deg"
    assert df.task.dtype == np.int64 and list(df.task) == [0, 1]
    # Each row is its run's summary.
    for _, row in df.iterrows():
        run = triax.read_run(out / "runs" / f"t{row.task:04d}")
        assert run.outcome == "ok"
        assert row.peak_ratio == run.summary["peak_ratio"]
        assert row.particles == 1000
        # The run was sheared at its row's confining pressure.
        s3 = run.series.s3.iloc[-1]
        assert s3 == pytest.approx(row["shear.confining_pressure"], rel=0.05)
    # read_study again is the same table; and every numeric column is what study.csv says.
    again = triax.read_study(out)
    assert again.equals(df)
    plain = pd.read_csv(out / "study.csv")
    for c in df.columns:
        if df[c].dtype.kind in "fi":
            assert np.allclose(df[c], plain[c], equal_nan=True, rtol=0, atol=0), c


def test_a_study_without_the_cli_is_a_config_error_naming_the_remedy(tmp_path, monkeypatch):
    monkeypatch.delenv("TRIAX_BIN", raising=False)
    monkeypatch.setenv("PATH", str(tmp_path))
    with pytest.raises(triax.ConfigError, match="TRIAX_BIN"):
        triax.study(tmp_path / "none.toml", out=tmp_path / "s")
    assert not (tmp_path / "s").exists()


def test_a_bad_study_file_is_the_clis_config_error(tmp_path):
    file = tmp_path / "bad.toml"
    file.write_text('[grid]\n"shear.confining_presure" = [1e5]\n')
    with pytest.raises(triax.ConfigError, match="confining_presure"):
        triax.study(file, out=tmp_path / "s", exe=cli_binary(), dry_run=True)


def test_read_study_of_a_directory_without_one_says_collect(tmp_path):
    with pytest.raises(triax.ConfigError, match="triax study collect"):
        triax.read_study(tmp_path)


def test_paper_runs_ctc_and_psc_from_a_sample_and_writes_the_report(tmp_path):
    out = tmp_path / "paper"
    p = triax.paper(
        out=out, sample=SAMPLE1000, engine=triax.Engine("cpu", threads=2),
        shear__max_axial_strain=0.003
    )
    assert p.ctc.outcome == "ok" and p.psc.outcome == "ok"
    assert p.sample.N == 1000
    ctc, psc = p.ctc.series, p.psc.series
    # CTC keeps σ2 = σ3; plane strain holds ε2 = 0 and σ2 rises above σ3.
    assert np.allclose(ctc.s2, ctc.s3, rtol=0.02)
    assert np.allclose(psc.eps2, 0, atol=1e-9)
    assert psc.s2.iloc[-1] > 1.05 * psc.s3.iloc[-1]
    # The report is the CLI's report.json, with its checks and figures in out.
    assert p.report == json.loads((out / "report.json").read_text())
    assert p.checks and all("holds" in c for c in p.checks)
    assert (out / "report.md").exists()
    assert p.report["figures"] and all((out / f).exists() for f in p.report["figures"])
    assert p.report["reduced"]  # 1000 spheres to 0.3 %: indicative, and it says so


def test_paper_with_a_missing_sample_is_a_config_error(tmp_path):
    with pytest.raises(triax.ConfigError, match="nowhere.bin"):
        triax.paper(out=tmp_path / "p", sample=tmp_path / "nowhere.bin", engine=CPU1)
