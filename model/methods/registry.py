"""The one registry of generation methods, read by the pipeline (``pipeline.generate``, the service,
the CLI) and by the HO3D benchmark (``evaluate.benchmark.run_benchmark``, ``forcegrasp benchmark``).

``register_method(name, factory)`` with ``factory() -> GraspMethod`` (``.base``); ``get_method``
builds and loads it once per process. Built in: ``physics``, ``physics-checked``, ``palm-under``,
``heuristic-wrap``, ``force-aware`` and its ablation ``avg-force`` when a generator checkpoint
exists (``register_force_aware``), and the ablation ``no-force`` when a no-force checkpoint exists
(``register_ablations``); each of these three generator methods also as ``<name>-checked``, its
candidates ranked by the MuJoCo hold test (``methods.checked``), and as ``<name>-held``, the same
ranking with the hold test under the request's gravity only. ``force-aware`` and ``avg-force``
keep the least-energy of ``force_aware.DRAWS_PER_GRASP`` generator draws per grasp; their checked
and held variants rank single draws (the candidates they were measured with), and their
``-ranked`` variants optimise the ``force_aware.CANDIDATES_PER_GRASP`` least-energy draws and keep
the one whose contacts hold best under many gravity directions (``ranked``); ``no-force-ranked``
ranks as many draws, which have no energy to order them by.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from forcegrasp.model.methods.ablations import (
    AvgForceMethod,
    NoForceMethod,
    no_force_checkpoint_exists,
)
from forcegrasp.model.methods.base import GraspMethod
from forcegrasp.model.methods.checked import checked
from forcegrasp.model.methods.force_aware import ForceAwareMethod, checkpoint_exists
from forcegrasp.model.methods.physics import (
    PhysicsCheckedMethod,
    PhysicsMethod,
)
from forcegrasp.model.methods.reference import REFERENCE_METHODS, ReferenceMethod


class UnknownMethod(KeyError):
    """No method is registered under that name; ``str()`` lists the registered ones."""

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0]) if self.args else "unknown method"


def _unknown(name: str) -> UnknownMethod:
    return UnknownMethod(f"unknown method {name!r}; registered: {', '.join(method_names())}")


_FACTORIES: dict[str, Callable[[], GraspMethod]] = {}
_INSTANCES: dict[str, GraspMethod] = {}
_LOCK = threading.Lock()


def register_method(name: str, factory: Callable[[], GraspMethod]) -> None:
    """Register ``factory() -> GraspMethod`` under ``name`` (replacing an earlier one)."""
    if not name or not isinstance(name, str):
        raise ValueError("a method needs a non-empty name")
    if not callable(factory):
        raise TypeError(f"method {name!r} needs a callable factory")
    with _LOCK:
        _FACTORIES[name] = factory
        _INSTANCES.pop(name, None)


def unregister_method(name: str) -> None:
    """Forget ``name`` (no error when it is not registered)."""
    with _LOCK:
        _FACTORIES.pop(name, None)
        _INSTANCES.pop(name, None)


def method_names() -> list[str]:
    return sorted(_FACTORIES)


def get_method(name: str) -> GraspMethod:
    """The loaded method ``name``. Raises ``UnknownMethod`` or ``MethodUnavailable``."""
    with _LOCK:
        if name not in _FACTORIES:
            raise _unknown(name)
        inst = _INSTANCES.get(name)
        if inst is None:
            inst = _FACTORIES[name]()
            inst.load()
            _INSTANCES[name] = inst
        return inst


def load_methods(names: Sequence[str] | None = None) -> dict[str, str]:
    """Load each method's models once. Returns name -> ``"loaded"`` or the reason it is not."""
    status: dict[str, str] = {}
    if names is None or "all" in names:
        names = method_names()
    for name in names:
        try:
            get_method(name)
            status[name] = "loaded"
        except UnknownMethod:
            status[name] = f"unknown method (registered: {', '.join(method_names())})"
        except Exception as e:  # missing module, missing checkpoint, ...
            status[name] = f"unavailable: {type(e).__name__}: {e}"
    return status


def benchmark_fn(name: str) -> Callable[[Any, int, int], Any]:
    """Method ``name`` as the benchmark calls it: ``fn(obj, n, seed) -> HandOutput`` of ``n``
    grasps in ``obj``'s canonical frame (gravity -z)."""
    if name not in _FACTORIES:
        raise _unknown(name)
    down = np.array([0.0, 0.0, -1.0])

    def fn(obj: Any, n: int, seed: int) -> Any:
        return get_method(name).synthesize(obj, n, down, seed, None).hand

    fn.__name__ = name
    note = getattr(_FACTORIES[name], "ranking_note", None)  # a caveat for the report, if any
    if note:
        fn.ranking_note = note  # type: ignore[attr-defined]
    return fn


def _reference(name: str) -> Callable[[], GraspMethod]:
    return lambda: ReferenceMethod(name)


def ranked(method_class: type) -> Callable[[], GraspMethod]:
    """The registry's factory of the ``-ranked`` variant of a generator method: its
    ``force_aware.CANDIDATES_PER_GRASP`` least-energy draws per grasp optimised, the one that holds
    best under many gravity directions kept (the force-closure QP, no simulator)."""
    from forcegrasp.model.force_aware import CANDIDATES_PER_GRASP

    return lambda: method_class(candidates=CANDIDATES_PER_GRASP)


def register_force_aware() -> None:
    """``force-aware``, ``force-aware-ranked``, ``force-aware-checked`` and ``force-aware-held`` are
    offered when a generator checkpoint exists (shipped or configured)."""
    if checkpoint_exists():
        register_method("force-aware", ForceAwareMethod)
        register_method("force-aware-ranked", ranked(ForceAwareMethod))
        register_method("force-aware-checked", checked(ForceAwareMethod, draws_per_grasp=1))
        register_method(
            "force-aware-held", checked(ForceAwareMethod, six_directions=False, draws_per_grasp=1)
        )


def register_ablations() -> None:
    """The paper's force ablations (``forcegrasp.model.ablations``): ``avg-force`` when the
    force-aware checkpoint exists (it uses that one), ``no-force`` when its own checkpoint does
    (``$FORCEGRASP_NO_FORCE_CHECKPOINT`` or the shipped ``no_force.pt``)."""
    if checkpoint_exists():
        register_method("avg-force", AvgForceMethod)
        register_method("avg-force-ranked", ranked(AvgForceMethod))
        register_method("avg-force-checked", checked(AvgForceMethod, draws_per_grasp=1))
        register_method(
            "avg-force-held", checked(AvgForceMethod, six_directions=False, draws_per_grasp=1)
        )
    if no_force_checkpoint_exists():
        register_method("no-force", NoForceMethod)
        register_method("no-force-ranked", ranked(NoForceMethod))
        register_method("no-force-checked", checked(NoForceMethod))
        register_method("no-force-held", checked(NoForceMethod, six_directions=False))


# The method a request gets when it names none. ``force-aware`` since 2026-12-25: its HO3D row is at
# least the ``physics`` row on stable at 1 s and on distinction (issue 11's rule; the README's
# results). ``forcegrasp.api.DEFAULT_METHOD`` is the same name for the wire models and the SDK.
DEFAULT_METHOD = "force-aware"


def _register_builtins() -> None:
    register_method("physics", PhysicsMethod)
    register_method("physics-checked", PhysicsCheckedMethod)
    for name in REFERENCE_METHODS:
        register_method(name, _reference(name))
    register_force_aware()
    register_ablations()


_register_builtins()
