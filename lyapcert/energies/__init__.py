"""Energy families behind one certificate interface.

``make(name, dim, **options)`` builds a registered family; ``names()`` lists them and
``options(name)`` gives a family's options with their defaults. Each family lives in its own
module and declares what holds for it by construction (:class:`EnergyProperties`), its
options (:mod:`lyapcert.energies.option_spec`) and its capabilities (``has_closed_form_grad``,
``has_gradient_norm_bound``, ``fit_methods``).
"""

from .base import SMOOTHNESS, Energy, EnergyProperties, at_least
from .registry import family, from_file_dict, load_energy, make, names, options, register

# Importing a family module registers it, in this order: names() lists the families in registration order.
# isort: off
from .qf import QuadraticEnergy
from .wsaqf import WSAQFEnergy
from .sos import SOSEnergy
from .icnn import ICNNEnergy
from .neum import NEUMEnergy
from .ref import PaperReshapedEnergy, ReshapedEnergy
# isort: on

__all__ = [
    "Energy",
    "EnergyProperties",
    "ICNNEnergy",
    "NEUMEnergy",
    "SOSEnergy",
    "WSAQFEnergy",
    "PaperReshapedEnergy",
    "QuadraticEnergy",
    "ReshapedEnergy",
    "family",
    "from_file_dict",
    "load_energy",
    "make",
    "names",
    "options",
    "register",
    "SMOOTHNESS",
    "at_least",
]
