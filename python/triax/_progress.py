"""Progress of the runs: a tqdm bar per phase of each run when tqdm is installed, silent otherwise.

triax's engine ticks its progress (``triax::console``: a phase such as "shear ctc", the fraction
done, the step, what it reads now); here each tick moves the bar of its run's phase. The CLI's
own bars and progress lines on stderr are not printed from Python; log lines still are.
"""

from __future__ import annotations

import threading
from typing import Any, Dict, Optional, Tuple

from . import _triax


class _Bars:
    """One tqdm bar per running phase (several runs tick at once: the paper's CTC and PSC)."""

    def __init__(self, tqdm: Any) -> None:
        self._tqdm = tqdm
        self._bars: Dict[int, Tuple[str, Any]] = {}
        self._lock = threading.Lock()

    def __call__(
        self, run: int, phase: Optional[str], fraction: Optional[float], step: int, detail: str
    ) -> None:
        with self._lock:
            if phase is None:
                self._close(run)
                return
            held = self._bars.get(run)
            if held is None or held[0] != phase:
                self._close(run)
                # A phase of known length counts percent; one of unknown length, steps.
                total = 100.0 if fraction is not None else None
                unit = "%" if fraction is not None else " steps"
                bar = self._tqdm(total=total, desc=phase, unit=unit, leave=True)
                held = self._bars[run] = (phase, bar)
            bar = held[1]
            at = 100.0 * fraction if fraction is not None else float(step)
            bar.set_postfix_str(detail, refresh=False)
            bar.update(at - bar.n)

    def _close(self, run: int) -> None:
        held = self._bars.pop(run, None)
        if held is not None:
            held[1].close()


def _tqdm() -> Any:
    """tqdm's bar class (``tqdm.auto``: widgets in Jupyter), or None where tqdm is not installed."""
    try:
        from tqdm.auto import tqdm
    except ImportError:
        return None
    return tqdm


def set_progress(on: Optional[bool] = None) -> bool:
    """Where the runs' progress goes: ``None`` (the default at import): tqdm bars when tqdm is
    installed, else nothing; ``True``: tqdm bars (``ImportError`` without tqdm); ``False``:
    nothing. Returns whether bars are shown."""
    tqdm = None if on is False else _tqdm()
    if on is True and tqdm is None:
        raise ImportError("set_progress(True) needs tqdm: pip install tqdm")
    _triax.progress_to(None if tqdm is None else _Bars(tqdm))
    return tqdm is not None


set_progress()
