"""Numerical core of engraver_ros: the working head's model, laws and signals (no rclpy)."""

from .control import (
                      LAW_NAMES,
                      PD,
                      ComputedTorque,
                      ControlLaw,
                      PDGravity,
                      RodReference,
                      RodState,
                      discrete_loop_radius,
                      gain_margin,
                      home_rod_mass,
                      late_gain_margins,
                      make_law,
)
from .disturbance import (
                      Disturbance,
                      NoDisturbance,
                      Pulse,
                      Sinusoid,
                      Step,
                      UniformRandom,
                      make_disturbance,
)
from .dynamics import Dynamics, RodSpaceTerms
from .integrator import Plant, PlantDivergedError, PlantStep
from .kernel import saturate
from .kinematics import Kinematics, WorkspaceError
from .params import ConfigError, MachineParams, load_machine_params, read_ros_parameters
from .scenario import (
                      DEFAULT_GAINS,
                      ControllerConfig,
                      Scenario,
                      load_controller_config,
                      load_scenario,
)
from .simulate import SimulationResult, simulate
from .trajectory import Circle, Hold, Line, SmoothStart, TipSample, Trajectory, make_trajectory

__all__ = [
                      'DEFAULT_GAINS',
                      'LAW_NAMES',
                      'PD',
                      'Circle',
                      'ComputedTorque',
                      'ConfigError',
                      'ControlLaw',
                      'ControllerConfig',
                      'Disturbance',
                      'Dynamics',
                      'Hold',
                      'Kinematics',
                      'Line',
                      'MachineParams',
                      'NoDisturbance',
                      'PDGravity',
                      'Plant',
                      'PlantDivergedError', 'PlantStep',
                      'Pulse',
                      'RodReference',
                      'RodSpaceTerms',
                      'RodState',
                      'Scenario',
                      'SimulationResult',
                      'Sinusoid',
                      'SmoothStart',
                      'Step',
                      'TipSample',
                      'Trajectory',
                      'UniformRandom',
                      'WorkspaceError',
                      'discrete_loop_radius', 'gain_margin', 'home_rod_mass',
                      'late_gain_margins',
                      'load_controller_config',
                      'load_machine_params',
                      'load_scenario',
                      'make_disturbance',
                      'make_law',
                      'make_trajectory',
                      'read_ros_parameters',
                      'saturate',
                      'simulate',
]
