"""Progress: tqdm bars per phase when tqdm is installed, nothing when it is not."""

import re
import sys
import types

import pytest

import triax
from conftest import CPU1, PAPER, SAMPLE1000


class FakeBar:
    """Records what a tqdm bar is told."""

    made = []

    def __init__(self, total=None, desc=None, unit=None, leave=None):
        self.total, self.desc, self.n, self.closed, self.postfix = total, desc, 0.0, False, ""
        FakeBar.made.append(self)

    def update(self, d):
        self.n += d

    def set_postfix_str(self, s, refresh=True):
        self.postfix = s

    def close(self):
        self.closed = True


#: A progress line of the console (src/console.rs `plain_line`), which the CLI writes to a pipe.
PROGRESS_LINE = re.compile(r"shear ctc: \d+ %")


def test_the_cli_writes_progress_lines_to_a_pipe(cli, tmp_path):
    # What the two tests below look for is what the console prints without a sink.
    from conftest import ctc_args

    assert PROGRESS_LINE.search(cli(*ctc_args(tmp_path / "cli", 0.001)).stderr)


def shear(out):
    return triax.shear(
        triax.Sample.load(SAMPLE1000), triax.Config(PAPER), path="ctc", out=out,
        engine=CPU1, shear__max_axial_strain=0.001,
    )


@pytest.fixture
def fake_tqdm(monkeypatch):
    auto = types.ModuleType("tqdm.auto")
    auto.tqdm = FakeBar
    pkg = types.ModuleType("tqdm")
    pkg.auto = auto
    monkeypatch.setitem(sys.modules, "tqdm", pkg)
    monkeypatch.setitem(sys.modules, "tqdm.auto", auto)
    FakeBar.made = []
    yield FakeBar
    triax.set_progress()


def test_with_tqdm_a_shear_moves_a_bar_to_its_end(fake_tqdm, tmp_path, capfd):
    assert triax.set_progress() is True
    shear(tmp_path / "bar")
    bars = [b for b in fake_tqdm.made if b.desc == "shear ctc"]
    assert len(bars) == 1, [b.desc for b in fake_tqdm.made]
    bar = bars[0]
    assert bar.total == 100.0
    assert bar.n == pytest.approx(100.0, abs=1.0)
    assert "ε1" in bar.postfix and bar.closed
    # The console's own progress lines ("shear ctc: 35 % (…)") are not printed besides the bar.
    assert not PROGRESS_LINE.search(capfd.readouterr().err)


def test_without_tqdm_a_shear_is_silent_but_for_its_log(monkeypatch, tmp_path, capfd):
    monkeypatch.setitem(sys.modules, "tqdm", None)
    monkeypatch.setitem(sys.modules, "tqdm.auto", None)
    assert triax.set_progress() is False
    with pytest.raises(ImportError, match="pip install tqdm"):
        triax.set_progress(True)
    shear(tmp_path / "quiet")
    err = capfd.readouterr().err
    assert not PROGRESS_LINE.search(err), err
    assert "[triax]" in err  # the log lines still come
