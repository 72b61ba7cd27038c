"""The ``ers`` command line.

It sits outside the domain core (``ers``) because it wires the core to the model store,
the service and the workers, which the core must not import (DESIGN section 6).
"""
