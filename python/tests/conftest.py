"""Shared paths: the repository, its committed 1000-sphere sample, the paper config and the CLI."""

import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

import triax

ROOT = Path(__file__).resolve().parents[2]
SAMPLE1000 = ROOT / "tests" / "data" / "sample1000.bin"
PAPER = ROOT / "configs" / "paper.toml"


def cli_binary() -> Path:
    """The CLI built beside the package (`cargo build --release`), or TRIAX_BIN."""
    return Path(os.environ.get("TRIAX_BIN", ROOT / "target" / "release" / "triax"))


@pytest.fixture
def cli():
    """Run the CLI with arguments; returns the CompletedProcess (text)."""
    exe = cli_binary()
    if not exe.exists():
        pytest.fail(f"the CLI is not built at {exe}: run `cargo build --release` or set TRIAX_BIN")

    def run(*args, check=True):
        r = subprocess.run([str(exe), *map(str, args)], capture_output=True, text=True)
        if check and r.returncode != 0:
            raise AssertionError(f"triax {' '.join(map(str, args))}: exit {r.returncode}\n{r.stderr}")
        return r

    return run


def ctc_args(out, strain):
    """`triax shear` of the committed sample on one CPU thread, as tests/signals.rs runs it."""
    return [
        "shear", "--config", PAPER, "--sample", SAMPLE1000, "--path", "ctc",
        "--backend", "cpu", "--threads", "1",
        "--set", f"shear.max_axial_strain={strain}", "--out", out,
    ]


PYTHON = sys.executable

#: The engine of the tests' runs: the CPU on one thread, as `ctc_args` runs the CLI.
CPU1 = triax.Engine("cpu", threads=1)


def interrupted_child(script, out, stop_on):
    """`python -c script SAMPLE1000 PAPER out`, sent SIGINT on its first stderr line for which
    `stop_on(line)` holds (a log line, never a fixed time); its exit code and whole stderr."""
    child = subprocess.Popen(
        [PYTHON, "-c", script, str(SAMPLE1000), str(PAPER), str(out)],
        stderr=subprocess.PIPE, text=True,
    )
    log = []
    for line in child.stderr:
        log.append(line)
        if stop_on(line):
            child.send_signal(signal.SIGINT)
            break
    log += child.stderr.readlines()
    return child.wait(timeout=120), "".join(log)
