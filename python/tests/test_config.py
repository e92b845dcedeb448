"""Config through the CLI's key table, units and validation; errors as the CLI's exit classes."""

import tomllib

import pytest

import triax
from conftest import ROOT


def test_version_is_the_crates():
    cargo = tomllib.loads((ROOT / "Cargo.toml").read_text())
    assert triax.__version__ == cargo["package"]["version"]


def test_a_unit_string_is_parsed_as_the_cli_does():
    cfg = triax.Config()
    cfg["shear.confining_pressure"] = "200kPa"
    assert cfg["shear.confining_pressure"] == pytest.approx(200e3)
    cfg["shear.max_axial_strain"] = "1%"
    assert cfg["shear.max_axial_strain"] == pytest.approx(0.01)
    assert "shear.max_axial_strain=1%" in cfg.sets
    # The paper's default is untouched by another Config.
    assert triax.Config()["shear.max_axial_strain"] != pytest.approx(0.01)


def test_explain_is_triax_config_key(cli):
    text = cli("config", "shear.confining_pressure").stdout
    assert triax.Config.explain("shear.confining_pressure").strip() == text.strip()
    assert "confining" in text


def cli_error(cli, *sets):
    args = []
    for s in sets:
        args += ["--set", s]
    r = cli("prepare", "--out", "/nonexistent-never-written/s.bin", *args, check=False)
    return r.returncode, r.stderr.strip().removeprefix("triax: error: ")


@pytest.mark.parametrize(
    "key, value",
    [
        ("shear.confining_presure", "200kPa"),  # an unknown key: "did you mean"
        ("sample.particles", "-5"),  # out of range
        ("shear.confining_pressure", "200 parsecs"),  # a bad unit
    ],
)
def test_bad_input_is_a_config_error_with_the_clis_message(cli, key, value):
    cfg = triax.Config()
    with pytest.raises(triax.ConfigError) as e:
        cfg[key] = value
    code, message = cli_error(cli, f"{key}={value}")
    assert code == 2 == e.value.exit_code
    assert str(e.value) == message
    assert isinstance(e.value, triax.TriaxError) and isinstance(e.value, ValueError)
    # The failed set left the config as it was.
    assert cfg.sets == []


def test_a_missing_config_file_is_bad_input():
    with pytest.raises(triax.ConfigError, match="cannot read config file"):
        triax.Config("no-such-config.toml")


def test_exception_classes_follow_the_exit_codes():
    assert [c.exit_code for c in (triax.TriaxError, triax.ConfigError, triax.DeviceError,
                                  triax.PhysicsError, triax.Interrupted)] == [1, 2, 3, 4, 5]
    assert issubclass(triax.Interrupted, KeyboardInterrupt)
    assert issubclass(triax.Interrupted, triax.TriaxError)


def test_a_bad_gpu_precision_is_the_clis_config_error(cli, tmp_path, monkeypatch):
    from conftest import SAMPLE1000

    monkeypatch.setenv("TRIAX_GPU_PRECISION", "bogus")
    with pytest.raises(triax.ConfigError) as e:
        triax.shear(SAMPLE1000, path="ctc", out=tmp_path / "py", engine=triax.Engine("cpu"))
    r = cli("shear", "--sample", SAMPLE1000, "--path", "ctc", "--out", tmp_path / "cli",
            "--backend", "cpu", check=False)
    assert r.returncode == 2
    assert str(e.value) == r.stderr.strip().splitlines()[-1].removeprefix("triax: error: ")
    assert not (tmp_path / "py").exists()
