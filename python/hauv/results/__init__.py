"""What the engines return: `Run`, `MonteCarloResult`, `Comparison` and `Capability`, with
their tables, a `.plot(...)` that calls into hauv.plotting, and `.save(path)`; `load`
reads any of them back."""

from ..io import read_result
from .capability import Capability, HoldingPower
from .montecarlo import Comparison, MonteCarloResult
from .recovery import Recovery
from .run import Run
from .studies import SobolIndices, WorstCase

_BY_KIND = {"hauv.Run": Run, "hauv.MonteCarloResult": MonteCarloResult, "hauv.Comparison": Comparison,
            "hauv.Capability": Capability, "hauv.Recovery": Recovery, "hauv.Sobol": SobolIndices, "hauv.WorstCase": WorstCase}


def load(path):
    """A result that `.save(path)` wrote: a Run, MonteCarloResult, Comparison, Capability, or
    a study's result (hauv.study's SobolIndices, WorstCase, Recovery).

    The file is read without running any of its content (no pickle) and checked as any
    input is: its configuration as a scenario file, each column for its name, kind and
    length, and the configuration against the hash it was saved with.

    Parameters
    ----------
    path : str or os.PathLike
        A result file (Parquet) that hauv wrote, by ``.save`` or by the command line.

    Returns
    -------
    Run, MonteCarloResult, Comparison or Capability
        Equal to what was saved, bit for bit; re-running what it records (its scenario,
        controller, allocation, seed and settings) gives the same numbers.

    Raises
    ------
    hauv.ConfigError
        The file is missing, no hauv result, written in a newer format, damaged, or edited
        so that its configuration no longer matches its hash.
    ImportError
        pyarrow is not installed (``pip install 'hauv[tables]'``).

    Examples
    --------
    >>> import pathlib, tempfile
    >>> import hauv
    >>> run = hauv.simulate(hauv.Scenario(duration=1.0), seed=4)
    >>> back = hauv.load(run.save(pathlib.Path(tempfile.mkdtemp()) / "run.parquet"))
    >>> bool((back.state == run.state).all()), back.seed
    (True, 4)
    """
    stored = read_result(path)
    return _BY_KIND[stored.kind]._from(stored)


__all__ = ["Capability", "Comparison", "HoldingPower", "MonteCarloResult", "Run", "load"]
