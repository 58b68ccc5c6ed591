"""Machine model: xacro → URDF, error injection, and Pinocchio-backed kinematics."""

from machtool.machine.description import (
    Axis,
    MachineDescription,
    load_machine_description,
    machines_directory,
    resolve_machine_path,
)
from machtool.machine.injection import error_htm, injected_urdf, parametric_urdf
from machtool.machine.machine import Machine, MachineState

__all__ = [
    "Axis",
    "Machine",
    "MachineDescription",
    "MachineState",
    "error_htm",
    "injected_urdf",
    "load_machine_description",
    "machines_directory",
    "parametric_urdf",
    "resolve_machine_path",
]
