"""Array layouts shared by the kernels and the Python above them: each is defined here once.

``PROPERTY_COLUMNS`` names the columns of the per-element property array ``props`` (e, 7), which
:meth:`hmenv.Structure.element_properties` fills and every kernel reads through the ``P_*``
indices below:

* ``length`` l0 (m), ``EA`` (N), ``GJ`` torsion, ``EI2`` bending about the width axis d2 (the
  x-z plane of a planar beam), ``EI3`` bending about the thickness axis d3 (N m^2),
  ``shear_penalty`` k_s (N, the stiffness that holds the Kirchhoff constraint), ``area`` A (m^2).

Columns 1-5 are stiffnesses, each proportional to the shear modulus G (E = 2 (1 + nu) G with a
fixed nu) and to the element's rigidity factor; ``STIFFNESS_COLUMNS`` is that slice.
"""

from __future__ import annotations

PROPERTY_COLUMNS = ("length", "EA", "GJ", "EI2", "EI3", "shear_penalty", "area")
P_LENGTH, P_EA, P_GJ, P_EI2, P_EI3, P_SHEAR, P_AREA = range(len(PROPERTY_COLUMNS))
#: The columns proportional to the shear modulus: props[:, STIFFNESS_COLUMNS].
STIFFNESS_COLUMNS = slice(P_EA, P_SHEAR + 1)

#: Node components: translations x, y, z (0-2) and rotations about x, y, z (3-5).
SPATIAL_COMPONENTS = (0, 1, 2, 3, 4, 5)
#: Components kept by the x-z plane symmetry: x and z translations, rotation about y.
PLANAR_COMPONENTS = (0, 2, 4)
#: The rest, which a planar state leaves at zero: y translation, rotations about x and z.
OUT_OF_PLANE_COMPONENTS = (1, 3, 5)
#: The one component of a planar chain solved in its rotations alone: the rotation about y.
CHAIN_COMPONENTS = (4,)
#: The out-of-plane components a chain's certificate keeps: the rotations about x and z (its y
#: translations eliminated, as its in-plane translations are).
CHAIN_OUT_OF_PLANE_COMPONENTS = (3, 5)
