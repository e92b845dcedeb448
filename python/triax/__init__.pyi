"""Type stubs of the triax Python package (units in each docstring; SI throughout)."""

import os
from pathlib import Path
from typing import Any, Callable, Dict, List, Literal, NamedTuple, Optional, Union

import numpy as np

from .errors import ConfigError as ConfigError
from .errors import DeviceError as DeviceError
from .errors import Interrupted as Interrupted
from .errors import PhysicsError as PhysicsError
from .errors import TriaxError as TriaxError

__version__: str
PathLike = Union[str, os.PathLike[str]]
Backend = Literal["cpu", "gpu", "auto"]
StressPath = Literal["ctc", "psc", "cte", "tc-p", "tt", "cv"]

#: Unit of each series column ("Pa", "s", "J", "-").
UNITS: Dict[str, str]

class Config:
    """The built-in paper config (``Config()``) or a TOML file, with ``--set``-style overrides
    (``cfg["shear.confining_pressure"] = "200kPa"``); bad keys/values raise ConfigError."""

    warnings: List[str]
    def __init__(self, path: Optional[PathLike] = None, **sets: Any) -> None: ...
    @property
    def path(self) -> Optional[str]: ...
    @property
    def sets(self) -> List[str]: ...
    def __setitem__(self, key: str, value: Any) -> None: ...
    def __getitem__(self, key: str) -> Any:
        """The value in SI units (Pa, m, s, kg/m³; strains as fractions)."""
    def keys(self) -> List[str]: ...
    def to_dict(self) -> Dict[str, Any]: ...
    def to_toml(self) -> str: ...
    def copy(self) -> Config: ...
    @staticmethod
    def explain(key: str) -> str: ...

def explain(key: str) -> str: ...

class Sample:
    """A sample file (triax prepare's sample.bin) and its sidecar, as arrays."""

    file: Path
    positions: np.ndarray  # (N, 3) m
    reduced_positions: np.ndarray  # (N, 3) in [0, 1)
    radii: np.ndarray  # (N,) m
    velocities: np.ndarray  # (N, 3) m/s, relative to the affine field
    angular_velocities: np.ndarray  # (N, 3) rad/s
    contacts: np.ndarray  # (M, 2) sphere indices, i < j
    tangential_forces: np.ndarray  # (M, 3) N, on i
    cell: np.ndarray  # (3,) m
    config_toml: str
    sidecar: Optional[Dict[str, Any]]
    def __init__(self, file: PathLike) -> None: ...
    @classmethod
    def load(cls, file: PathLike) -> Sample: ...
    def save(self, file: PathLike) -> Sample: ...
    @property
    def N(self) -> int: ...
    @property
    def e0(self) -> float:
        """Void ratio after preparation (–)."""
    @property
    def CN0(self) -> float:
        """Coordination number after preparation (–)."""

class Engine:
    """The engine of a call (the CLI's engine flags): ``backend``, ``threads`` (0: all cores),
    ``adapter`` (None: TRIAX_ADAPTER), ``gpu_precision`` (None: TRIAX_GPU_PRECISION, else "df").
    Each call also takes these four as keywords of its own (``backend="cpu"``)."""

    backend: Backend
    threads: int
    adapter: Optional[str]
    gpu_precision: Optional[Literal["df", "f64", "auto"]]
    def __init__(
        self,
        backend: Backend = "auto",
        threads: int = 0,
        adapter: Optional[str] = None,
        gpu_precision: Optional[Literal["df", "f64", "auto"]] = None,
    ) -> None: ...

def prepare(
    cfg: Optional[Config] = None,
    *,
    out: PathLike,
    engine: Optional[Engine] = None,
    resume: bool = False,
    overwrite: bool = False,
    **engine_keywords: Any,
) -> Sample: ...

class Run:
    """A run directory: series (DataFrame or dict of arrays, + p, q [Pa], q_over_p, eps_q [–],
    phi_deg, lode_deg [degrees], dilatancy_rate D = 1 − dεv/dε1 [–]),
    summary (dict), outcome ("ok" | "failed" | "interrupted" | None)."""

    dir: Path
    columns: List[str]
    summary: Optional[Dict[str, Any]]
    config_toml: Optional[str]
    def __init__(self, dir: PathLike) -> None: ...
    @property
    def outcome(self) -> Optional[str]: ...
    @property
    def arrays(self) -> Dict[str, np.ndarray]: ...
    @property
    def series(self) -> Any:
        """A pandas DataFrame (units in .attrs["units"]) if pandas is importable, else arrays."""

def shear(
    sample: Union[Sample, PathLike],
    cfg: Optional[Config] = None,
    *,
    path: StressPath,
    out: PathLike,
    engine: Optional[Engine] = None,
    resume: bool = False,
    overwrite: bool = False,
    **overrides: Any,
) -> Run: ...
def read_run(dir: PathLike) -> Run: ...

class Paper:
    """What ``paper`` made in ``dir``: the ``sample`` it sheared, the ``ctc`` and ``psc`` runs
    (dir/ctc, dir/psc), ``report`` (report.json as a dict; figures as PNG + SVG in ``dir``)."""

    dir: Path
    sample: Sample
    ctc: Run
    psc: Run
    report: Dict[str, Any]
    def __init__(self, dir: PathLike, sample: Sample, report: Dict[str, Any]) -> None: ...
    @property
    def checks(self) -> List[Dict[str, Any]]:
        """The paper's conclusion checks: name, measure, value, threshold, holds (bool)."""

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
    """``triax paper``: the sample (prepared, or ``sample``), CTC and PSC to
    ``shear.max_axial_strain`` (a fraction; "10%" by default), the report in ``out``."""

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
    """``triax study FILE --out OUT``: its jobs as processes of the triax CLI (``exe``, TRIAX_BIN
    or ``triax`` on PATH); returns ``read_study(out)`` (None for Slurm or ``dry_run``)."""

def read_study(dir: PathLike) -> Any:
    """dir/study.csv as a DataFrame (dict of arrays without pandas), one typed column per varied
    key (in the key's SI unit), units in ``.attrs["units"]`` (Pa, deg, s, "–")."""

def set_progress(on: Optional[bool] = None) -> bool:
    """Progress bars: None, tqdm's when installed (the default); True, tqdm's (ImportError
    without it); False, none. Returns whether bars are shown."""

class Row(NamedTuple):
    """One series row of an ``Experiment``: series.csv's columns (SI: strains –, stresses Pa,
    time s, energy J; ``UNITS``) and the invariants (p, q Pa; q_over_p, eps_q, dilatancy_rate –;
    phi_deg, lode_deg degrees). ``di`` is NaN here (it needs the rows after it)."""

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
    """A shear advanced step by step on the crate's shear session, into the run directory
    ``out`` (``triax shear``'s); advanced in pieces along one path it is one ``shear`` call."""

    dir: Path
    path: str
    rows: List[Row]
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
    ) -> None: ...
    def advance(self, strain: Optional[float] = None) -> List[Row]:
        """On by Δε1 = ``strain`` (–) along the current path (None: to the run's end)."""
    def until(self, predicate: Callable[[Row], bool]) -> List[Row]:
        """Row by row until ``predicate(row)`` holds or the run ends."""
    def set_path(
        self,
        path: StressPath,
        *,
        rate: Optional[float] = None,
        confining: Optional[float] = None,
        b: Optional[float] = None,
    ) -> None:
        """Another path from the next servo interval, a new stage: ``rate`` strain per step (–,
        > 0), ``confining`` (Pa), ``b`` (–)."""
    def snapshot(self) -> Dict[str, np.ndarray]:
        """The particles now (positions m, radii m, velocities m/s, tangential forces N …)."""
    def checkpoint(self) -> Run:
        """On to the next restart boundary, a checkpoint there; the run ends "interrupted",
        resumable by ``shear(…, resume=True)`` (one-path runs only)."""
    def finish(self) -> Run:
        """End the run at its newest row (summary.json written); its ``Run``."""
    @property
    def series(self) -> Any:
        """The rows taken so far (DataFrame, or a dict of arrays without pandas)."""
    def __enter__(self) -> Experiment: ...
    def __exit__(self, *exc: Any) -> None: ...
