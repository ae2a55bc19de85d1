"""Pure plant models: one right-hand side per plant plus frozen parameter dataclasses.

Nothing here imports an environment or a controller; controllers import the nominal models
from here, environments the true ones.
"""
