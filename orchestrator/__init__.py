"""SLIDE-PM: slope failure -> mud flow propagation -> building damage, on FreeFEM.

The Python API (docs/api.md): ``load_case``, ``run``, ``report``, ``study``."""
__version__ = "0.1.0"

from .api import RunResult, Verdict, report, run, study  # noqa: E402
from .case import load_case  # noqa: E402

__all__ = ["load_case", "run", "report", "study", "RunResult", "Verdict", "__version__"]
