"""Physical constants used by the homeostat core.

Only quantities of nature live here (Stefan-Boltzmann, the Celsius offset, ...).
Anything one might tune (decay rates, gains, heat-model coefficients that a study may
vary) is a configuration value in ``conf/`` and a field of a config dataclass.
"""

STEFAN_BOLTZMANN = 5.67e-8
"""Stefan-Boltzmann constant, in W / (m^2 K^4), as used by the reference heat model."""

CELSIUS_TO_KELVIN = 273.15
"""Offset between the Celsius and Kelvin scales, in K."""
