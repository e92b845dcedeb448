"""triax from Python: the CLI's configs, samples and shears as objects, results as numpy/pandas.

Every call runs the same library code as the ``triax`` command (``triax prepare``, ``triax shear``),
so a run directory written from here is the CLI's, byte for byte, and the CLI's ``--resume``
continues it. Units are SI throughout (Pa, m, s, kg/m³); strains are fractions (0.01 is 1 %),
compression positive. Errors are ``triax.TriaxError`` subclasses carrying the CLI's messages.

    import triax
    cfg = triax.Config()                          # the built-in paper config
    cfg["shear.max_axial_strain"] = "1%"          # the CLI's units and checks
    sample = triax.Sample.load("tests/data/sample1000.bin")
    run = triax.shear(sample, cfg, path="ctc", out="out/ctc")
    run.series[["eps1", "q", "p", "q_over_p"]]    # pandas DataFrame, units in .attrs["units"]
"""

from __future__ import annotations

import json
import os
import shutil
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Dict, List, Literal, NamedTuple, Optional, Union

import numpy as np

from . import _triax
from ._progress import set_progress
from .errors import ConfigError, DeviceError, Interrupted, PhysicsError, TriaxError

__all__ = [
    "Config",
    "ConfigError",
    "DeviceError",
    "Engine",
    "Experiment",
    "Interrupted",
    "Paper",
    "PhysicsError",
    "Row",
    "Run",
    "Sample",
    "TriaxError",
    "UNITS",
    "explain",
    "paper",
    "prepare",
    "read_run",
    "read_study",
    "set_progress",
    "shear",
    "study",
]

__version__: str = _triax.version()

PathLike = Union[str, "os.PathLike[str]"]
Backend = Literal["cpu", "gpu", "auto"]
GpuPrecision = Literal["df", "f64", "auto"]
StressPath = Literal["ctc", "psc", "cte", "tc-p", "tt", "cv"]

#: Units of the series columns (series.csv, SI) and of the columns added here.
UNITS: Dict[str, str] = {
    "step": "-",
    "stage": "-",
    "time": "s",
    "eps1": "-",
    "eps2": "-",
    "eps3": "-",
    "epsv": "-",
    "s1": "Pa",
    "s2": "Pa",
    "s3": "Pa",
    "ratio": "-",
    "b": "-",
    "di": "-",
    "void_ratio": "-",
    "cn": "-",
    "n_contacts": "-",
    "sliding_fraction": "-",
    "h11": "-",
    "h22": "-",
    "h33": "-",
    "hs11": "-",
    "hs22": "-",
    "hs33": "-",
    "hw11": "-",
    "hw22": "-",
    "hw33": "-",
    "kinetic_energy": "J",
    "unbalanced": "-",
    # Micromechanics (measure::micro): fabric and force anisotropies, the stress–force–fabric q/p,
    # the strong and weak networks, the mechanical coordination number (all dimensionless).
    **{
        k: "-"
        for k in [
            "a_c", "a_n", "a_t", "sff_qp", "sff_residual", "qp_strong", "qp_weak",
            "weak_share", "strong_fraction", "cn_mech", "rattler_fraction", "fn_tail",
        ]
    },
    # pdf of fn/<fn> in [k/4, (k+1)/4): per unit of fn/<fn>.
    **{f"fn_pdf_{k:02d}": "-" for k in range(20)},
    # The invariants added (triax's measure::Invariants, the summary's and the reports' formula).
    "p": "Pa",
    "q": "Pa",
    "q_over_p": "-",
    "eps_q": "-",
    "phi_deg": "deg",
    "lode_deg": "deg",
    "dilatancy_rate": "-",
}


def _value_text(value: Any) -> str:
    """A Python value as the CLI's ``--set key=VALUE`` text (a string passes as it is: "200kPa")."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_value_text(v) for v in value) + "]"
    return str(value)


class Config:
    """A config: the built-in paper config (``Config()``) or a TOML file (``Config("my.toml")``),
    with overrides set by key as the CLI's ``--set``: ``cfg["shear.confining_pressure"] = "200kPa"``.

    Keys, units ("100kPa", "1%", "1us", "3mm"), ranges and checks are the CLI's own; a bad key or
    value raises ``ConfigError`` with the CLI's message. ``cfg[key]`` reads a value as the run's
    config.toml writes it (SI units). ``triax config`` (or ``cfg.explain(key)``) documents each key.
    """

    def __init__(self, path: Optional[PathLike] = None, **sets: Any) -> None:
        self._path: Optional[str] = None if path is None else os.fspath(path)
        self._sets: List[str] = []
        self._check()
        for key, value in sets.items():
            self[key.replace("__", ".")] = value

    def _check(self, sets: Optional[List[str]] = None) -> None:
        values, warnings = _triax.config_values(self._path, self._sets if sets is None else sets)
        self._values = dict(values)
        self.warnings: List[str] = warnings

    @property
    def path(self) -> Optional[str]:
        """The TOML file this config was read from (None: the built-in paper config)."""
        return self._path

    @property
    def sets(self) -> List[str]:
        """The overrides, as the CLI's ``--set KEY=VALUE`` arguments."""
        return list(self._sets)

    def __setitem__(self, key: str, value: Any) -> None:
        sets = self._sets + [f"{key}={_value_text(value)}"]
        self._check(sets)
        self._sets = sets

    def __getitem__(self, key: str) -> Any:
        if key not in self._values:
            # The CLI's message for an unknown key (with its "did you mean").
            _triax.explain(key)
            raise ConfigError(f"'{key}' is a section; name one of its keys")
        text = self._values[key]
        try:
            return tomllib.loads(f"v = {text}")["v"]
        except tomllib.TOMLDecodeError:
            return text

    def keys(self) -> List[str]:
        return list(self._values)

    def to_dict(self) -> Dict[str, Any]:
        """Every key and its value (SI units), as the run directory's config.toml holds them."""
        return {k: self[k] for k in self._values}

    def to_toml(self) -> str:
        """The config as TOML text (a run directory's config.toml)."""
        return _triax.config_toml(self._path, self._sets)

    def copy(self) -> "Config":
        c = Config.__new__(Config)
        c._path, c._sets = self._path, list(self._sets)
        c._values, c.warnings = dict(self._values), list(self.warnings)
        return c

    @staticmethod
    def explain(key: str) -> str:
        """``triax config KEY``: what the key means, its default, unit and allowed range."""
        return _triax.explain(key)

    def __repr__(self) -> str:
        source = self._path or "paper"
        return f"Config({source!r}, sets={self._sets!r})"


def explain(key: str) -> str:
    """``triax config KEY``: one key (or a section) explained."""
    return _triax.explain(key)


class Sample:
    """A prepared sample file (``triax prepare``'s sample.bin) and its sidecar.

    Arrays are SI: ``positions`` (N×3, m, in the periodic cell ``cell``), ``radii`` (N, m),
    ``velocities`` (N×3, m/s, relative to the affine field), ``angular_velocities`` (N×3, rad/s),
    ``contacts`` (M×2 sphere indices i < j), ``tangential_forces`` (M×3, N, on i).
    """

    def __init__(self, file: PathLike) -> None:
        self.file = Path(file)
        d = _triax.load_sample(os.fspath(self.file))
        self.positions: np.ndarray = d["positions"]
        self.reduced_positions: np.ndarray = d["reduced_positions"]
        self.radii: np.ndarray = d["radii"]
        self.velocities: np.ndarray = d["velocities"]
        self.angular_velocities: np.ndarray = d["angular_velocities"]
        self.contacts: np.ndarray = d["contacts"]
        self.tangential_forces: np.ndarray = d["tangential_forces"]
        self.cell: np.ndarray = np.asarray(d["cell"])
        self.config_toml: str = d["config"]
        self.sidecar: Optional[Dict[str, Any]] = (
            None if d["sidecar"] is None else json.loads(d["sidecar"])
        )

    @classmethod
    def load(cls, file: PathLike) -> "Sample":
        """Read a sample file (a ``.bin`` written by ``triax prepare``/``triax.prepare``)."""
        return cls(file)

    def save(self, file: PathLike) -> "Sample":
        """Copy the sample file and its sidecar to ``file``; returns the copy."""
        import shutil

        file = Path(file)
        file.parent.mkdir(parents=True, exist_ok=True)
        for src, dst in [(self.file, file), (_sidecar(self.file), _sidecar(file))]:
            if src.exists():
                tmp = dst.with_name(dst.name + ".tmp")
                shutil.copyfile(src, tmp)
                os.replace(tmp, dst)
        return Sample(file)

    @property
    def N(self) -> int:
        """Number of spheres."""
        return int(self.radii.shape[0])

    @property
    def e0(self) -> float:
        """Void ratio after preparation (–): the sidecar's, else from the cell and the radii."""
        if self.sidecar and "e0" in self.sidecar:
            return float(self.sidecar["e0"])
        solid = float(np.sum(4.0 / 3.0 * np.pi * self.radii**3))
        return float(np.prod(self.cell)) / solid - 1.0

    @property
    def CN0(self) -> float:
        """Coordination number 2·contacts/N after preparation (–)."""
        if self.sidecar and "cn0" in self.sidecar:
            return float(self.sidecar["cn0"])
        return 2.0 * self.contacts.shape[0] / self.N

    def __repr__(self) -> str:
        return f"Sample({os.fspath(self.file)!r}, N={self.N})"


def _sidecar(file: Path) -> Path:
    return file.with_name(file.name + ".json")


@dataclass(frozen=True)
class Engine:
    """The engine a call runs on, the CLI's ``--backend``, ``--threads``, ``--adapter`` and
    ``--gpu-precision``, decided at each call as the CLI decides them (``auto`` resolved and said,
    the threads capped at the cores): ``shear(sample, engine=triax.Engine("cpu", threads=1), …)``.

    ``backend``: "cpu" (f64 reference), "gpu" or "auto" (default); ``threads``: CPU threads (0, the
    default: all cores; results do not depend on it; a study's jobs each get this many);
    ``adapter``: a GPU adapter name filter (default None: TRIAX_ADAPTER); ``gpu_precision``: "df",
    "f64" or "auto" (default None: TRIAX_GPU_PRECISION, else "df").
    """

    backend: Backend = "auto"
    threads: int = 0
    adapter: Optional[str] = None
    gpu_precision: Optional[GpuPrecision] = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "threads", int(self.threads))


#: The keywords each call took before ``Engine`` (still accepted: ``backend="cpu", threads=1``).
_ENGINE_KEYWORDS = ("backend", "threads", "adapter", "gpu_precision")


def _engine(engine: Optional[Engine], keywords: Dict[str, Any]) -> Engine:
    """The engine of a call: ``engine``, or one of ``Engine``'s fields given as a keyword of the
    call (taken out of ``keywords``); both is a ``TypeError``."""
    given = {k: keywords.pop(k) for k in _ENGINE_KEYWORDS if k in keywords}
    if engine is None:
        return Engine(**given)
    if given:
        raise TypeError(f"pass the engine as engine= or as {', '.join(given)}=, not both")
    return engine


def prepare(
    cfg: Optional[Config] = None,
    *,
    out: PathLike,
    engine: Optional[Engine] = None,
    resume: bool = False,
    overwrite: bool = False,
    **engine_keywords: Any,
) -> Sample:
    """``triax prepare``: build and isotropically compress a sample to ``prepare.pressure`` (Pa) and
    save it to ``out`` (a directory gets ``out/sample.bin``; a path ending in ``.bin`` is the file).

    ``engine``: an ``Engine`` (default ``Engine()``; its fields are accepted as keywords too).
    Ctrl-C checkpoints it and raises ``Interrupted``; ``resume=True`` continues it.
    """
    engine = _engine(engine, engine_keywords)
    if engine_keywords:
        raise TypeError(f"prepare() got unexpected keyword arguments: {', '.join(engine_keywords)}")
    cfg = cfg if cfg is not None else Config()
    out = Path(out)
    file = out if out.suffix == ".bin" else out / "sample.bin"
    _triax.prepare(cfg.path, cfg.sets, os.fspath(file), engine, resume, overwrite)
    return Sample(file)


class Run:
    """A run directory (``triax shear``'s): its series, summary and outcome.

    ``series``: a pandas DataFrame when pandas is importable (units in ``series.attrs["units"]``),
    else a dict of numpy arrays; the columns of series.csv (SI, compression positive) plus each
    row's invariants as the summary computes them: ``p`` = (σ1+σ2+σ3)/3 (Pa), ``q`` =
    √(½[(σ1−σ2)² + (σ2−σ3)² + (σ3−σ1)²]) (Pa, σ1 − σ3 in CTC), ``q_over_p`` (–), ``eps_q`` (–),
    ``phi_deg`` and ``lode_deg`` (degrees), and ``dilatancy_rate``, Rowe's D = 1 − dεv/dε1 = 1 + ``di``
    (–, NaN where ``di`` is). ``summary``: summary.json as a
    dict; ``outcome``: its status ("ok", "failed", "interrupted"; None while there is none).
    """

    def __init__(self, dir: PathLike) -> None:
        self.dir = Path(dir)
        d = _triax.read_run(os.fspath(self.dir))
        self.columns: List[str] = list(d["columns"])
        self._arrays: Dict[str, np.ndarray] = dict(d["series"])
        self._invariants: Dict[str, np.ndarray] = dict(d["invariants"])
        self.summary: Optional[Dict[str, Any]] = (
            None if d["summary"] is None else json.loads(d["summary"])
        )
        self.config_toml: Optional[str] = d["config"]

    @property
    def outcome(self) -> Optional[str]:
        return None if self.summary is None else self.summary.get("status")

    @property
    def arrays(self) -> Dict[str, np.ndarray]:
        """The series as numpy arrays, with the invariants (p, q, q_over_p, eps_q, phi_deg,
        lode_deg) and dilatancy_rate added."""
        a = dict(self._arrays)
        a.update(self._invariants)
        return a

    @property
    def series(self) -> Any:
        a = self.arrays
        try:
            import pandas as pd
        except ImportError:
            return a
        df = pd.DataFrame({k: a[k] for k in self.columns + list(self._invariants)})
        df.attrs["units"] = {k: UNITS[k] for k in df.columns}
        return df

    def __repr__(self) -> str:
        return f"Run({os.fspath(self.dir)!r}, outcome={self.outcome!r})"


def shear(
    sample: Union[Sample, PathLike],
    cfg: Optional[Config] = None,
    *,
    path: Optional[StressPath] = None,
    out: PathLike,
    engine: Optional[Engine] = None,
    resume: bool = False,
    overwrite: bool = False,
    **overrides: Any,
) -> Run:
    """``triax shear``: shear ``sample`` along the stress ``path`` ("ctc", "psc", "cte", "tc-p",
    "tt", "cv") into the run directory ``out``; with a config of a ``[program]``, leave ``path``
    out (its stages name their paths; ``ConfigError`` where neither or both are given).

    ``cfg``: the config of the material, run and shear (None: the sample's own, as the CLI without
    ``--config``); the ``[sample]`` and ``[prepare]`` sections are always the sample's.
    ``overrides``: more ``--set`` keys, ``section__key=value`` (``shear__max_axial_strain="1%"``).
    ``engine``: ``prepare``'s. The run directory is the CLI's for the same inputs. Ctrl-C
    checkpoints the run and raises ``Interrupted`` (a KeyboardInterrupt); ``resume=True`` or the
    CLI's ``--resume`` continues it.
    """
    engine = _engine(engine, overrides)
    inputs = _shear_inputs(sample, cfg, overrides, path)
    _triax.shear(inputs, os.fspath(out), engine, resume, overwrite)
    return Run(out)


def read_run(dir: PathLike) -> Run:
    """The run in directory ``dir`` (written by the CLI or by ``shear``), read through triax's
    records (the one reader of run directories)."""
    return Run(dir)


def _sets(cfg: Optional[Config], overrides: Dict[str, Any]) -> List[str]:
    """``cfg``'s overrides and ``overrides`` (``section__key=value``) as ``--set`` arguments."""
    return (cfg.sets if cfg is not None else []) + [
        f"{k.replace('__', '.')}={_value_text(v)}" for k, v in overrides.items()
    ]


def _shear_inputs(
    sample: Union[Sample, PathLike],
    cfg: Optional[Config],
    overrides: Dict[str, Any],
    path: Optional[str],
):
    """What a shear starts from, as the native calls take it (``ShearArgs``): whether a config is
    given (else the sample's own), its file (None: the built-in paper config), the ``--set``
    arguments, the sample file and the stress path (None: a ``[program]``'s)."""
    file = os.fspath(sample.file if isinstance(sample, Sample) else sample)
    return cfg is not None, None if cfg is None else cfg.path, _sets(cfg, overrides), file, path


class Paper:
    """What ``triax paper`` made in ``dir``: ``sample`` (the ``Sample`` it sheared), ``ctc`` and
    ``psc`` (their ``Run``s, in dir/ctc and dir/psc), ``report`` (report.json as a dict: the
    table, the conclusion checks with their verdicts, the figures' file names in ``dir``)."""

    def __init__(self, dir: PathLike, sample: Sample, report: Dict[str, Any]) -> None:
        self.dir = Path(dir)
        self.sample = sample
        self.ctc = Run(self.dir / "ctc")
        self.psc = Run(self.dir / "psc")
        self.report = report

    @property
    def checks(self) -> List[Dict[str, Any]]:
        """The paper's conclusion checks, each with ``holds`` (bool) and what it measured."""
        return list(self.report.get("checks", []))

    def __repr__(self) -> str:
        holds = sum(1 for c in self.checks if c.get("holds"))
        return f"Paper({os.fspath(self.dir)!r}, {holds}/{len(self.checks)} checks hold)"


def paper(
    cfg: Optional[Config] = None,
    *,
    out: PathLike = "out/paper",
    sample: Union[Sample, PathLike, None] = None,
    engine: Optional[Engine] = None,
    resume: bool = False,
    overwrite: bool = False,
    **overrides: Any,
) -> Paper:
    """``triax paper``, the CLI's main job: prepare the sample (or shear ``sample``, a saved one,
    whose ``[sample]`` and ``[prepare]`` are then the run's), CTC and PSC from it to
    ``shear.max_axial_strain`` into out/ctc and out/psc, and the report (report.md, report.json,
    figures 2–16 as PNG + SVG) in ``out``.

    ``cfg``: the config (None: the built-in paper config); ``overrides``: more ``--set`` keys,
    ``section__key=value`` (``sample__particles=1000``, ``shear__max_axial_strain="2%"``).
    ``resume=True`` is ``--resume``: keep what is finished, continue what was checkpointed.
    ``engine``: ``prepare``'s. At the paper's size (8000 spheres, 10 %) this takes
    minutes on a GPU and hours on a CPU; ``sample__particles=1000`` is a quick look.
    """
    file = None
    if sample is not None:
        file = os.fspath(sample.file if isinstance(sample, Sample) else sample)
    engine = _engine(engine, overrides)
    sets = _sets(cfg, overrides)
    report = _triax.paper(
        None if cfg is None else cfg.path, sets, os.fspath(out), file, engine, resume, overwrite
    )
    used = Sample(file) if file is not None else Sample(Path(out) / "sample.bin")
    return Paper(out, used, json.loads(report))


def _cli(exe: Optional[PathLike]) -> str:
    """The triax CLI a study's runner starts its jobs with: ``exe``, else TRIAX_BIN, else
    ``triax`` on PATH."""
    found = exe if exe is not None else os.environ.get("TRIAX_BIN") or shutil.which("triax")
    if found is None or not Path(found).is_file():
        raise ConfigError(
            "a study runs its jobs as `triax study task …` processes, and no triax CLI was found"
            + ("" if found is None else f" at {os.fspath(found)}")
            + ": pass exe=, set TRIAX_BIN, or put `triax` on PATH (`cargo install --path .` in the"
            " repository)"
        )
    return os.fspath(found)


def study(
    file: PathLike,
    *,
    out: PathLike,
    runner: Literal["local", "slurm"] = "local",
    jobs: Optional[int] = None,
    engine: Optional[Engine] = None,
    tasks: Optional[str] = None,
    dry_run: bool = False,
    exe: Optional[PathLike] = None,
    **overrides: Any,
) -> Any:
    """``triax study FILE --out OUT``: the study file's element tests, their plan in ``out``,
    run here (``runner="local"``: ``jobs`` at a time, default one per core, one on a GPU;
    ``engine.threads`` each, 0 the cores shared out) or submitted to Slurm
    (``runner="slurm"``), then collected into out/study.csv. Returns ``read_study(out)`` (None
    for Slurm or ``dry_run``).

    ``tasks``: only these task ids (as in tasks.csv, ``"0-5,9"``); ``overrides``: ``--set`` keys on
    the study's base (``shear__max_axial_strain="1%"``). The jobs are processes of the triax CLI
    (``exe``, else TRIAX_BIN, else ``triax`` on PATH), as the CLI's own runner starts them; a
    study run again keeps finished tasks and resumes checkpointed ones. Ctrl-C stops every job
    at its checkpoint and raises ``Interrupted``.
    """
    engine = _engine(engine, overrides)
    sets = _sets(None, overrides)
    _triax.study(
        os.fspath(file), sets, os.fspath(out), runner, _cli(exe), jobs, engine, tasks, dry_run
    )
    if dry_run or runner == "slurm":
        return None
    return read_study(out)


def read_study(dir: PathLike) -> Any:
    """dir/study.csv (``triax study``'s table, one row per task) read through triax's study
    module: a pandas DataFrame when pandas is importable (units in ``.attrs["units"]``), else a
    dict of numpy arrays (text columns as lists).

    Columns: ``task``, ``prep`` (ints), ``path``, ``overrides``, then one column per key the tasks
    vary, typed as the key is (a pressure a float in Pa, a seed an int, a method a str), then
    ``status`` and each run's headline (``peak_ratio``, ``phi_peak_deg`` …, NaN where a task has
    no summary yet) and the accuracy columns (docs/studies.md).
    """
    fields = _triax.read_study(os.fspath(dir))
    columns = {name: values for name, _, values in fields}
    units = {name: unit for name, unit, _ in fields}
    try:
        import pandas as pd
    except ImportError:
        return columns
    df = pd.DataFrame(columns)
    df.attrs["units"] = units
    return df


#: The columns the invariants add to a series (``Run.series``, ``Row``).
_INVARIANTS = ["p", "q", "q_over_p", "eps_q", "phi_deg", "lode_deg", "dilatancy_rate"]

class Row(NamedTuple):
    """One series row of an ``Experiment``: series.csv's columns (SI: strains –, stresses Pa,
    time s, energy J; ``UNITS``) and the invariants ``Run.series`` adds (p, q Pa; q_over_p,
    eps_q, dilatancy_rate –; phi_deg, lode_deg degrees). ``di`` is NaN here (it needs the rows
    after it). Its fields are the native ``COLUMNS`` and then ``_INVARIANTS``, in order (a
    test holds them to it), written out so that editors and type checkers know them."""

    step: int
    time: float
    eps1: float
    eps2: float
    eps3: float
    epsv: float
    s1: float
    s2: float
    s3: float
    ratio: float
    b: float
    di: float
    void_ratio: float
    cn: float
    n_contacts: int
    sliding_fraction: float
    h11: float
    h22: float
    h33: float
    hs11: float
    hs22: float
    hs33: float
    hw11: float
    hw22: float
    hw33: float
    kinetic_energy: float
    unbalanced: float
    a_c: float
    a_n: float
    a_t: float
    sff_qp: float
    sff_residual: float
    qp_strong: float
    qp_weak: float
    weak_share: float
    strong_fraction: float
    cn_mech: float
    rattler_fraction: float
    fn_pdf_00: float
    fn_pdf_01: float
    fn_pdf_02: float
    fn_pdf_03: float
    fn_pdf_04: float
    fn_pdf_05: float
    fn_pdf_06: float
    fn_pdf_07: float
    fn_pdf_08: float
    fn_pdf_09: float
    fn_pdf_10: float
    fn_pdf_11: float
    fn_pdf_12: float
    fn_pdf_13: float
    fn_pdf_14: float
    fn_pdf_15: float
    fn_pdf_16: float
    fn_pdf_17: float
    fn_pdf_18: float
    fn_pdf_19: float
    fn_tail: float
    stage: int
    p: float
    q: float
    q_over_p: float
    eps_q: float
    phi_deg: float
    lode_deg: float
    dilatancy_rate: float


class Experiment:
    """A shear advanced step by step from Python (YADE's PyRunner/doneHook without an engine loop),
    on the crate's shear session: the run directory ``out`` is ``triax shear``'s (identity.json,
    config.toml, series.csv as the rows come, summary.json at ``finish``), and an experiment
    advanced in pieces along one path gives the rows of one ``shear`` call.

    ``Experiment(sample, cfg, path="ctc", out="out/e")`` takes ``shear``'s arguments (``cfg``
    None: the sample's own config; ``engine`` an ``Engine``; ``overrides`` as
    ``shear__key=value``). Then:

    - ``advance(strain=Δε1)``: on along the current path by Δε1 (–; ε1 falls where the path
      extends x1), ``advance()`` to the run's end; returns the rows taken (``Row``s);
    - ``until(lambda row: row.q_over_p > 0.9)``: row by row until the predicate holds (that row
      the last taken) or the run ends;
    - ``set_path("cte")``: another stress path from the next servo interval, a new ``stage``
      (``rate`` strain per step, ``confining`` Pa, ``b`` –: default the config's ``[shear]``);
    - ``snapshot()``: the particles now as arrays (``Sample``'s names and units);
    - ``checkpoint()``: on to the next restart boundary, a checkpoint there, the run ends
      interrupted (resumable by ``shear(…, resume=True)`` or the CLI's ``--resume``);
    - ``finish()``: the run ends at its newest row; returns its ``Run`` (summary written).

    The run's steps are bounded as a shear's are: ``shear.max_axial_strain /
    shear.strain_per_step`` steps in all, whatever the path (raise ``shear.max_axial_strain`` for
    a long program). A row's dilatancy index ``di`` needs the rows after it: NaN in the rows
    returned here, there in ``finish()``'s series. Ctrl-C during a call stops the run at its next
    restart boundary with a checkpoint and raises ``Interrupted`` (a call that returns before a
    boundary raises a plain KeyboardInterrupt, the experiment still open). As a context manager
    it finishes on leaving.
    """

    def __init__(
        self,
        sample: Union[Sample, PathLike],
        cfg: Optional[Config] = None,
        *,
        path: StressPath,
        out: PathLike,
        engine: Optional[Engine] = None,
        overwrite: bool = False,
        **overrides: Any,
    ) -> None:
        self.dir = Path(out)
        self.path = path
        #: Every row taken so far.
        self.rows: List[Row] = []
        self._run: Optional[Run] = None
        engine = _engine(engine, overrides)
        inputs = _shear_inputs(sample, cfg, overrides, path)
        self._core = _triax.Experiment(inputs, os.fspath(out), engine, overwrite)

    def _take(self, d: Dict[str, Any]) -> List[Row]:
        arrays = {**d["series"], **d["invariants"]}
        columns = [arrays[k].tolist() for k in Row._fields]
        rows = [Row(*values) for values in zip(*columns)]
        self.rows.extend(rows)
        return rows

    def advance(self, strain: Optional[float] = None) -> List[Row]:
        """On by Δε1 = ``strain`` (–) along the current path, to the first row at or past it (the
        run's end, ``None``); the rows taken."""
        if strain is not None and not float(strain) > 0:
            raise ConfigError(
                f"advance(strain={strain!r}): Δε1 is a positive fraction (0.001 is 0.1 %); the path"
                " says which way ε1 goes (set_path)"
            )
        return self._take(self._core.advance(None if strain is None else float(strain)))

    def until(self, predicate: Callable[[Row], bool]) -> List[Row]:
        """Row by row until ``predicate(row)`` holds (that row the last taken) or the run ends;
        the rows taken."""
        taken: List[Row] = []
        while True:
            rows = self._take(self._core.next_row())
            if not rows:
                return taken
            taken.extend(rows)
            if predicate(rows[-1]):
                return taken

    def set_path(
        self,
        path: StressPath,
        *,
        rate: Optional[float] = None,
        confining: Optional[float] = None,
        b: Optional[float] = None,
    ) -> None:
        """Go on along ``path`` ("ctc", "cte", "psc", "tc-p", "tt", "cv") from the next servo
        interval, as a new stage (the rows' ``stage``): ``rate`` the driven axes' strain per step
        (–, > 0: the path says which way), ``confining`` the confined axes' stress (Pa), ``b``
        (–, for "tt"); each by default the config's ``[shear]``."""
        self._core.set_path(path, rate, confining, b)
        self.path = path

    def snapshot(self) -> Dict[str, np.ndarray]:
        """The particles now: ``positions`` (N×3, m), ``reduced_positions``, ``radii`` (m),
        ``velocities`` (m/s, relative to the affine field), ``angular_velocities`` (rad/s),
        ``contacts`` (M×2), ``tangential_forces`` (M×3, N, on i), ``cell`` (3, m)."""
        d = dict(self._core.snapshot())
        d["cell"] = np.asarray(d["cell"])
        return d

    def checkpoint(self) -> Run:
        """Stop at the next restart boundary (every 20 000 steps) with a checkpoint, as Ctrl-C
        stops a shear: the experiment ends there, its ``Run`` says "interrupted", and
        ``shear(…, resume=True)`` or ``triax shear … --resume`` continues it to the bits of a run
        never stopped. A run whose path was changed cannot be checkpointed yet (``ConfigError``;
        it goes on): resumed, it would go on along its first path."""
        if self._run is None:
            self._core.checkpoint()
            self._run = Run(self.dir)
        return self._run

    def finish(self) -> Run:
        """End the run at its newest row (summary.json written); its ``Run``."""
        if self._run is None:
            self._core.finish()
            self._run = Run(self.dir)
        return self._run

    @property
    def series(self) -> Any:
        """The rows taken so far as a DataFrame (a dict of arrays without pandas)."""
        arrays = {k: np.array([getattr(r, k) for r in self.rows]) for k in Row._fields}
        try:
            import pandas as pd
        except ImportError:
            return arrays
        df = pd.DataFrame(arrays)
        df.attrs["units"] = {k: UNITS[k] for k in df.columns}
        return df

    def __enter__(self) -> "Experiment":
        return self

    def __exit__(self, *exc: Any) -> None:
        if exc[0] is None:
            self.finish()

    def __repr__(self) -> str:
        at = self.rows[-1].eps1 if self.rows else 0.0
        return f"Experiment({os.fspath(self.dir)!r}, path={self.path!r}, eps1={at:.5f})"
