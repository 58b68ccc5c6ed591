"""machtool: volumetric error prediction and compensation of five-axis machine tools.

The method is M. Givi's (Polytechnique Montréal, 2015): ISO 230-1 geometric errors injected into a
URDF machine model, kinematics by Pinocchio, the volumetric error twist at every G-code block,
and a compensated ("ephemeral") G-code.
"""

from machtool.exceptions import MachtoolError

__version__ = "0.1.0"

__all__ = ["MachtoolError", "__version__"]
