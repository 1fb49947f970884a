"""qdesign: Q-filter design for disturbance observers (DOB/DOBC).

The path of the data: a :class:`Problem` (``load_problem``) -> a design route
(``design_hinf``, the paper's eq. (36); ``design_socp``, the convex route; ``design_nehari``,
the exact optimum of eq. (35)) -> a certified :class:`Design` -> comparison and simulation.

The package's subpackages are its layers, in import order (a module imports only from its
own layer and the ones before it; ``tests/test_structure.py`` holds it):

``qdesign.core``
    Numerics every layer shares: LTI helpers, grids, cones, filters in z, reduction, errors.
``qdesign.sim``
    The sampled loop as it runs (controllers in z, the loop's recursion) and the two-axes
    gimbal pod's simulator.
``qdesign.problem``
    A problem file: settings, measurements, blocks, the cost registry (eqs. 29, 34, 35),
    fitting a nominal plant to a sweep.
``qdesign.certified``
    Certificates: exact H-infinity norms and bounds off the grid, statuses, the design record.
``qdesign.loop``
    The loop that runs: margins, disk and time-domain specifications, the loop check of a
    design, saved and exported filters.
``qdesign.routes``
    The design routes: the convex route (``socp`` with its bases and solver back ends), the
    paper's ``hinf``, ``nehari``, the low-order search, the bound in z.
``qdesign.harness``
    Comparison, simulation, reports, figures, sweeps, ``init --from``.
``qdesign.cli``
    The command line, on top.

The names below are imported when first used (PEP 562), so that ``import qdesign`` and the
command line's ``--help`` do not pay for the numerical stack. The modules' paths before the
layers were packages (``qdesign.socp``, ``qdesign.costs``, ...) are kept as aliases of the
modules themselves (:data:`MOVED`).
"""

import importlib
import importlib.abc
import importlib.util
import sys

from ._version import __version__
from .core.errors import (
    DependencyError,
    ProblemError,
    QDesignError,
    SimulationDiverged,
    SolverError,
    SolverTimeout,
)

_LAZY = {
    "Problem": "problem", "load_problem": "problem", "problem_from_toml_text": "problem",
    "problem_from_dict": "problem", "embedded_data": "problem",
    "Design": "certified.result",
    "design_hinf": "routes.hinf",
    "design_socp": "routes.socp",
    "design_nehari": "routes.nehari",
    "design_low_order": "routes.loworder",
    "lower_bound": "routes.nehari",
    "compare": "harness.comparison",
    "certify": ("certified.verify", "certify"), "hinf_norm": "certified.verify",
    "gamma_lower_bound": "certified.verify", "asymptotic_bounds": "certified.verify",
    "run_sweep": "harness.sweep",
    "COSTS": ("problem.costs", "REGISTRY"), "costs_for": "problem.costs",
    "HinfOptions": "core.options", "SocpOptions": "core.options",
    "CertifyOptions": "core.options",
    "from_frd": "problem.measurement",
}

# Where each module lived before the layers were packages -> where it lives now. Importing
# an old path gives the module itself (not a copy), so monkeypatching and isinstance agree.
_LAYERS = {
    "core": "errors heavy io threads parallel options lti dob grid cone coeffs certificate "
            "reduce qformat podparams discrete",
    "problem": "settings measurement template blocks costs fit",
    "certified": "status spec bound_discrete verify records result",
    "loop": "margins diskspec timespec loopcheck saved export",
    "routes": "bound_z nehari hinf socp loworder basis solvers",
    "harness": "montecarlo report plots simulation comparison repro fromsweep sweep shippable "
               "loopplants",
}
MOVED = {f"{__name__}.{m}": f"{__name__}.{pkg}.{m}"
         for pkg, names in _LAYERS.items() for m in names.split()}
MOVED[f"{__name__}.sim.runs"] = f"{__name__}.harness.runs"


def _moved_to(name: str):
    """The module's path now, for a path it had before (or one inside a moved package)."""
    for old, new in MOVED.items():
        if name == old or name.startswith(old + "."):
            return new + name[len(old):]
    return None


class _OldPaths(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    """Resolves an old module path to the module at its new path (the same object)."""

    def __init__(self):
        self._specs = {}

    def find_spec(self, fullname, path=None, target=None):  # noqa: D102
        new = _moved_to(fullname)
        return None if new is None else importlib.util.spec_from_loader(fullname, self)

    def create_module(self, spec):  # noqa: D102
        module = importlib.import_module(_moved_to(spec.name))
        self._specs[spec.name] = module.__spec__
        return module

    def exec_module(self, module):  # noqa: D102
        # the import system set the alias' spec on the module: give it back its own
        module.__spec__ = self._specs.pop(module.__spec__.name, module.__spec__)


if not any(isinstance(f, _OldPaths) for f in sys.meta_path):
    sys.meta_path.insert(0, _OldPaths())

__all__ = [
    "__version__",
    "QDesignError",
    "ProblemError",
    "SolverError",
    "SolverTimeout",
    "DependencyError",
    "SimulationDiverged",
    *_LAZY,
]


def __getattr__(name):
    target = _LAZY.get(name)
    if target is None:
        try:  # a submodule (qdesign.core, qdesign.lti, ...): old paths resolve too
            return importlib.import_module(f".{name}", __name__)
        except ModuleNotFoundError:
            raise AttributeError(f"module 'qdesign' has no attribute {name!r}") from None
    module, attr = target if isinstance(target, tuple) else (target, name)
    value = getattr(importlib.import_module(f".{module}", __name__), attr)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(_LAZY))
