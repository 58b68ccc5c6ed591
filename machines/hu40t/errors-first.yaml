# Link errors of the HU40T-class five-axis machine (topology WCBXFZYSt), first set.
# Source: M. Givi, "Compensation of Relevant and Compensable Volumetric Errors for Five-Axis
# Machine Tools Based on Differential Kinematics", Polytechnique Montreal, 2015, Table 3-2,
# "First value" column. Thesis names in comments (the thesis writes the zero as a letter O).
description: >-
  HU40T (WCBXFZYSt) link errors, first set of Givi 2015, Table 3-2: the minimal set of
  Eq. 4-3 estimated with the SAMBA method (Mayer, 2012).
machine: hu40t
units: {length: um, angle: urad}
link_errors:
  EA0B: 4      # AOB  out-of-squareness of the B axis relative to the Z axis   [urad]
  EC0B: -3     # COB  out-of-squareness of the B axis relative to the X axis   [urad]
  EX0C: -103   # XOC  distance between the B and C axes                         [um]
  EA0C: 4      # AOC  out-of-squareness of the C axis relative to the B axis   [urad]
  EB0C: 23     # BOC  out-of-squareness of the C axis relative to the X axis   [urad]
  EB0Z: -30    # BOZ  out-of-squareness of the Z axis relative to the X axis   [urad]
  EA0Y: 1      # AOY  out-of-squareness of the Y axis relative to the Z axis   [urad]
  EC0Y: 26     # COY  out-of-squareness of the Y axis relative to the X axis   [urad]
