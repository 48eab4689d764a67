"""The values that several pressure steps read, declared once: a case file sets them as keys
of its ``[scheme]`` table, and every step that names one in its ``shared_params`` gets the
same value (``sphframe schemes NAME`` shows them)."""

from sphframe import Param

#: The pressure-gradient form of the scheme: the gradient ``pressure_correction`` applies and,
#: with ``pressure_projection``, the one the projection is orthogonal for.
PRESSURE_GRADIENT = Param(
    "projection", "the pressure gradient that pressure_correction applies: 'symmetric' (the "
    "paper, Eq. 5; pairwise antisymmetric), 'corrected' (Bonet & Lok's corrected difference, "
    "exact for a linear pressure at every particle; docs/method.md) or 'projection' (the "
    "gradient pressure_projection solved with, which keeps the projection orthogonal; needs "
    "that step). pressure_projection needs 'corrected' or 'projection' ('projection' with its "
    "surface_correction, 'corrected' with formulation = 'ppe')", str,
    choices=("symmetric", "corrected", "projection"))

#: The gain limit of the gradient-correction matrices L_i, which the projection and the
#: corrected gradient must share (they use the same L).
MAX_CORRECTION_GAIN = Param(
    3.0, "particles whose gradient-correction matrix amplifies more than this (splashes, jet "
    "tips) use the uncorrected difference gradient: in the corrected gradient, the projection "
    "and the consistent Laplacian of pressure_explicit alike", gt=1.0)
