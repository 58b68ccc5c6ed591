# Example error file for the HU40T-class machine exercising every part of the format:
# the first link-error set of Givi 2015, Table 3-2 (SAMBA estimates), plus error motions.
# THE ERROR-MOTION VALUES ARE ILLUSTRATIVE, NOT MEASURED: plausible magnitudes for a machine of
# this size (a few um, a few urad), invented to exercise tables, periodic tables and polynomials.
description: >-
  HU40T (WCBXFZYSt): link errors of Givi 2015, Table 3-2, first set (SAMBA estimates), plus
  illustrative (not measured) error motions: a table for the linear X axis, a polynomial for Z
  and a full-turn periodic table for the rotary C axis.
machine: hu40t
units: {length: um, angle: urad}
link_errors:
  EA0B: 4
  EC0B: -3
  EX0C: -103
  EA0C: 4
  EB0C: 23
  EB0Z: -30
  EA0Y: 1
  EC0Y: 26
error_motions:
  # Linear axis: values held constant beyond the table ends (zero slope).
  X:
    position_unit: mm
    columns: [position, EXX, EYX, EZX, EAX, EBX, ECX]
    table:
      - [-300, -2.4, 0.0, -0.5, 1.5, -3.0, 2.0]
      - [-200, -1.5, 1.2, 0.4, 1.0, -1.8, 1.4]
      - [-100, -0.9, 1.8, 1.0, 0.4, -0.7, 0.6]
      - [0, 0.0, 2.0, 1.3, 0.0, 0.0, 0.0]
      - [100, 0.7, 1.6, 1.1, -0.5, 0.9, -0.4]
      - [200, 1.8, 0.9, 0.5, -1.1, 2.1, -1.2]
      - [300, 2.6, -0.2, -0.6, -1.8, 3.2, -2.1]
  # Polynomial: c_k in um (or urad) per mm^k.
  Z:
    position_unit: mm
    polynomial:
      EZZ: [0, 0.006]
      EXZ: [0, 0, 2.0e-5]
      EYZ: [0, 0.002, -1.0e-5]
      EAZ: [0, 0.004]
      EBZ: [0.5, 0, -1.5e-5]
  # Rotary axis, one full turn: the last row (360 deg) repeats the first (0 deg).
  C:
    position_unit: deg
    columns: [position, EXC, EYC, EZC, EAC, EBC, ECC]
    table:
      - [0, 1.20, 0.00, 0.50, 0.00, -1.50, 0.00]
      - [45, 0.85, 0.87, 0.00, 1.41, -1.06, 1.77]
      - [90, 0.00, 0.80, -0.50, 2.00, 0.00, 5.50]
      - [135, -0.85, 0.27, 0.00, 1.41, 1.06, 1.77]
      - [180, -1.20, 0.00, 0.50, 0.00, 1.50, 0.00]
      - [225, -0.85, -0.27, 0.00, -1.41, 1.06, -1.77]
      - [270, 0.00, -0.80, -0.50, -2.00, 0.00, -5.50]
      - [315, 0.85, -0.87, 0.00, -1.41, -1.06, -1.77]
      - [360, 1.20, 0.00, 0.50, 0.00, -1.50, 0.00]
