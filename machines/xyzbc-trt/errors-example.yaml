# Example link errors for an XYZBC trunnion-table machine (B tilting trunnion carrying the C
# rotary table; X Y Z linear axes), using a minimal set of eight link errors.
# THE VALUES ARE ILLUSTRATIVE, NOT MEASURED: tens of um / urad, typical magnitudes only.
description: >-
  XYZBC trunnion (table-table) machine: illustrative, not measured, link errors of the minimal
  set EA0B EC0B EX0C EA0C EB0C EC0X EA0Z EB0Z.
machine: xyzbc-trt
units: {length: um, angle: urad}
link_errors:
  EA0B: 25     # out-of-squareness of the B axis about X              [urad]
  EC0B: -18    # out-of-squareness of the B axis about Z              [urad]
  EX0C: 42     # position error of the C axis along X (B-C offset)    [um]
  EA0C: 15     # out-of-squareness of the C axis about X              [urad]
  EB0C: -32    # out-of-squareness of the C axis about Y              [urad]
  EC0X: 12     # out-of-squareness of the X axis about Z              [urad]
  EA0Z: -20    # out-of-squareness of the Z axis about X              [urad]
  EB0Z: 28     # out-of-squareness of the Z axis about Y              [urad]
