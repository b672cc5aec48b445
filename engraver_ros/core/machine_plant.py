"""The 5-DOF machine's plant in joint terms, one interface for both kinematic modes.

The plant simulator node and :func:`~engraver_ros.core.machine_simulate.simulate_machine`
step the machine through this interface, so that the graph and the one-process loop run
the same floats:

- ``head_only`` (:class:`ClampedPlant`): the gantry is held at home by an ideal clamp and
  its drives are off; the plant is the head's own :class:`~engraver_ros.core.integrator.
  Plant` (the clamped machine's dynamics exactly), bit for bit the head-only plant. A
  command with a non-zero gantry effort is refused (:meth:`MachinePlant.check_efforts`):
  a clamped axis takes no drive force, and quietly dropping one would change the run.
- ``tcp`` (:class:`TcpPlant`): the coupled :class:`~engraver_ros.core.gantry_dynamics.
  GantryPlant`, all five efforts applied.

Joints in JointState order (gantry_x, gantry_y, rod_1, rod_2, rod_3): positions [m],
rates [m/s], efforts [N] (axis forces, then rod forces, positive extending the rod).
"""

from __future__ import annotations

import abc
from collections.abc import Sequence
from typing import Any

from .gantry_dynamics import GantryPlant
from .integrator import Plant
from .kernel import Vec
from .params import MachineParams

__all__ = ['ClampedPlant', 'MachinePlant', 'TcpPlant', 'make_machine_plant']

Vec5 = tuple[float, float, float, float, float]
#: (tip position in world [m], alpha [rad], beta [rad]).
ToolPoseValues = tuple[Vec, float, float]


class MachinePlant(abc.ABC):
    """A plant of the whole machine, stepped with the five efforts held over a period."""

    mode: str
    dt_s: float

    @property
    @abc.abstractmethod
    def steps(self) -> int:
        """Steps taken."""

    @property
    @abc.abstractmethod
    def time_s(self) -> float:
        """Sim time of the state [s]."""

    @property
    @abc.abstractmethod
    def saturated_steps(self) -> int:
        """Steps in which a commanded effort was clipped at its limit."""

    @property
    @abc.abstractmethod
    def applied_efforts(self) -> Vec5:
        """Efforts applied over the last step, after saturation [N] (0 while braked)."""

    @abc.abstractmethod
    def joint_state_values(self) -> tuple[list[float], list[float]]:
        """Joint positions [m] and rates [m/s], five each, as plain floats."""

    @abc.abstractmethod
    def tool_pose_values(self) -> ToolPoseValues:
        """The true tool: tip in world [m] and the tool axis' tilts alpha, beta [rad]."""

    @abc.abstractmethod
    def check_efforts(self, efforts: Vec5) -> None:
        """Refuse efforts this plant cannot apply as given.

        Raises:
            ValueError: the reason (``head_only``: a non-zero effort on a clamped axis).
        """

    @abc.abstractmethod
    def propose(self, efforts: Vec5, tip_force: Sequence[float]) -> Any:
        """Integrate one period from the current state without taking it.

        Raises:
            ValueError: bad efforts (:meth:`check_efforts`) or a non-finite input.
            PlantDivergedError: the state became non-finite or tilted beyond the model.
        """

    @abc.abstractmethod
    def commit(self, step: Any) -> None:
        """Take a step made by :meth:`propose` from the current state."""

    @abc.abstractmethod
    def hold(self) -> None:
        """One period braked: every joint locked where it is, at rest, no drive force."""

    def step(self, efforts: Vec5, tip_force: Sequence[float] = (0.0, 0.0, 0.0)) -> None:
        """Advance one period with the efforts [N] and a tool-tip force [N, world] held."""
        self.commit(self.propose(efforts, tip_force))


class ClampedPlant(MachinePlant):
    """``head_only``: the gantry clamped at home, the head's :class:`Plant` (the paper)."""

    mode = 'head_only'

    def __init__(self, params: MachineParams, dt_s: float, substeps: int = 1,
                 pose: Any = None) -> None:
        """The head at ``pose`` (alpha [rad], beta [rad], zp [m]; home when None), at rest."""
        self.head = Plant(params, dt_s, substeps=substeps, pose=pose)
        self.dt_s = self.head.dt_s

    @property
    def steps(self) -> int:
        return self.head.steps

    @property
    def time_s(self) -> float:
        return self.head.time_s

    @property
    def saturated_steps(self) -> int:
        return self.head.saturated_steps

    @property
    def applied_efforts(self) -> Vec5:
        f = self.head.applied_forces
        return (0.0, 0.0, f[0], f[1], f[2])

    def joint_state_values(self) -> tuple[list[float], list[float]]:
        lengths, rates = self.head.rod_state_values()
        return [0.0, 0.0, *lengths], [0.0, 0.0, *rates]

    def tool_pose_values(self) -> ToolPoseValues:
        x = self.head._x
        return self.head.tip_position(), x[0], x[1]

    def check_efforts(self, efforts: Vec5) -> None:
        if efforts[0] != 0.0 or efforts[1] != 0.0:
            raise ValueError(f'head_only: the gantry is clamped at home and takes no drive '
                             f'force, got gantry efforts ({efforts[0]:.6g}, {efforts[1]:.6g})'
                             ' N (they must be 0)')

    def propose(self, efforts: Vec5, tip_force: Sequence[float]) -> Any:
        self.check_efforts(efforts)
        return self.head.propose(efforts[2:], tip_force)

    def commit(self, step: Any) -> None:
        self.head.commit(step)

    def hold(self) -> None:
        self.head.hold()


class TcpPlant(MachinePlant):
    """``tcp``: the coupled gantry and head (:class:`GantryPlant`), five efforts applied."""

    mode = 'tcp'

    def __init__(self, params: MachineParams, dt_s: float, substeps: int = 1,
                 state: Any = None) -> None:
        """The machine at pose-space ``state`` (x_g, y_g [m], alpha, beta [rad], zp [m];
        gantry at 0 and head at home when None), at rest."""
        self.machine = GantryPlant(params, dt_s, substeps=substeps, state=state)
        self.dt_s = self.machine.dt_s

    @property
    def steps(self) -> int:
        return self.machine.steps

    @property
    def time_s(self) -> float:
        return self.machine.time_s

    @property
    def saturated_steps(self) -> int:
        return self.machine.saturated_steps

    @property
    def applied_efforts(self) -> Vec5:
        (fx, fy), (f1, f2, f3) = (self.machine.applied_axis_forces,
                                  self.machine.applied_rod_forces)
        return (fx, fy, f1, f2, f3)

    def joint_state_values(self) -> tuple[list[float], list[float]]:
        return self.machine.joint_state()

    def tool_pose_values(self) -> ToolPoseValues:
        x_g, y_g, a, b, z = self.machine.state
        tx, ty, tz = self.machine.dynamics.kernel.tip(a, b, z)  # base_link, moved by the gantry
        return (x_g + tx, y_g + ty, tz), a, b

    def check_efforts(self, efforts: Vec5) -> None:
        return None

    def propose(self, efforts: Vec5, tip_force: Sequence[float]) -> Any:
        return self.machine.propose(efforts[:2], efforts[2:], tip_force)

    def commit(self, step: Any) -> None:
        self.machine.commit(step)

    def hold(self) -> None:
        self.machine.hold()


def make_machine_plant(params: MachineParams, dt_s: float, substeps: int = 1,
                       pose: Any = None, mode: str | None = None) -> MachinePlant:
    """The plant of ``mode`` (None: ``params.kinematics``).

    Args:
        pose: head_only: (alpha, beta, zp); tcp: (x_g, y_g, alpha, beta, zp) or the
            head's three (the gantry at home); None: home.

    Raises:
        ValueError: unknown mode, or a bad period, substep count or pose.
    """
    mode = params.kinematics if mode is None else mode
    if mode == 'head_only':
        return ClampedPlant(params, dt_s, substeps=substeps, pose=pose)
    if mode == 'tcp':
        state = None if pose is None else (
            [0.0, 0.0, *pose] if len(pose) == 3 else list(pose))
        return TcpPlant(params, dt_s, substeps=substeps, state=state)
    raise ValueError(f"mode must be 'head_only' or 'tcp', got {mode!r}")
