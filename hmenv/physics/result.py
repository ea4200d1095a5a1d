"""Results of a forward solve: the same fields whichever solver produced them."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, eq=False)
class Path:
    """Intermediate states along the field ramp, for replays (F = number of frames).

    Attributes:
        step: (F,) int, the field step each frame belongs to.
        load: (F,) in [0, 1], how far the ramp from field k-1 to field k has gone.
        fields: (F, 3) T, the applied field at each frame.
        nodes: (F, n_nodes, 3) m.
        rotations: (F, n_nodes, 3, 3), node rotations from the reference configuration.
        time: (F,) s of simulated time (explicit solver), or None (static solver).
    """

    step: np.ndarray
    load: np.ndarray
    fields: np.ndarray
    nodes: np.ndarray
    rotations: np.ndarray
    time: np.ndarray | None = None

    @property
    def n_frames(self) -> int:
        return self.step.shape[0]


@dataclass(frozen=True, eq=False)
class SimulationResult:
    """Equilibria at the end of each field step of one design.

    Attributes:
        nodes: (n_steps, n_nodes, 3) m, equilibrium node positions at the end of each step.
        rotations: (n_steps, n_nodes, 3, 3), node frames: rotation from the reference.
        converged: (n_steps,) bool, the step reached equilibrium within tolerance.
        stable: (n_steps,) bool, the equilibrium is stable in 3-D (positive-definite tangent;
            a planar solve's out-of-plane block is checked too).
        jumped: (n_steps,) bool, the ramp into this step passed a limit point (snap-through)
            or left an unstable equilibrium.
        iterations: (n_steps,) int, Newton iterations (static) or time steps (explicit).
        residual: (n_steps,) scaled out-of-balance at the end of each step (static: the last
            Newton step's size, rad or fraction of the element length; explicit: the largest
            nodal force over EI / l0^2, and moment over EI / l0).
        reason: per step, "" when converged, otherwise why not.
        path: the frames along the ramp, or None if not recorded.
        solver: "static" or "explicit".
        left_plane: (n_steps,) bool, a problem symmetric about the x-z plane ended the step
            out of that plane (always False without that symmetry).
        exit_load: (n_steps,) fraction of the ramp into the step at which a planar path lost
            out-of-plane stability (static solver; NaN where it did not, or was not checked).
    """

    nodes: np.ndarray
    rotations: np.ndarray
    converged: np.ndarray
    stable: np.ndarray
    jumped: np.ndarray
    iterations: np.ndarray
    residual: np.ndarray
    reason: tuple
    path: Path | None
    solver: str
    left_plane: np.ndarray
    exit_load: np.ndarray

    @classmethod
    def of(
        cls, fields: dict[str, object], lazy: Callable[[str], np.ndarray] | None = None
    ) -> SimulationResult:
        """The result of ``fields`` (a dict of fields by name, taken as it is), made without
        the dataclass's ``__init__``: a fifth of its time, which a solver that calls it per
        solve of a few tens of microseconds notices. The fields are not checked.

        ``lazy``: a field that ``fields`` lacks is made by ``lazy(name)`` when it is first
        read, and the result keeps it (a user who reads the nodes alone does not pay for the
        per-step flags).
        """
        result = object.__new__(cls)
        if lazy is not None:
            fields["_lazy"] = lazy
        object.__setattr__(result, "__dict__", fields)
        return result

    def __getattr__(self, name: str) -> np.ndarray:
        # Called only for a name not in the instance's dict: a field left to ``of``'s lazy.
        lazy = self.__dict__.get("_lazy")
        if lazy is None or name not in SimulationResult.__dataclass_fields__:
            raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")
        value = lazy(name)
        object.__setattr__(self, name, value)
        return value

    @property
    def n_steps(self) -> int:
        return self.nodes.shape[0]

    @property
    def all_converged(self) -> bool:
        return bool(np.all(self.converged))


@dataclass(frozen=True, eq=False)
class BatchResult:
    """Equilibria of a population of designs on one structure (D designs).

    Attributes:
        nodes: (D, n_steps, n_nodes, 3) m.
        rotations: (D, n_steps, n_nodes, 3, 3), node frames (what the adjoint needs).
        converged, stable, jumped, left_plane: (D, n_steps) bool, as in SimulationResult.
        iterations: (D, n_steps) int.
        solver: "static" or "explicit".
    """

    nodes: np.ndarray
    rotations: np.ndarray
    converged: np.ndarray
    stable: np.ndarray
    jumped: np.ndarray
    iterations: np.ndarray
    left_plane: np.ndarray
    solver: str

    def __len__(self) -> int:
        return self.nodes.shape[0]
