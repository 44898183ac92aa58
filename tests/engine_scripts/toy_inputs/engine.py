"""The toy engine's declaration (what the kit's process reads; it imports no engine)."""
from shpbkit.engines.base import Engine, register


class ToyEngine(Engine):
    name = "toy"
    description = "toy engine of the tests (nothing moves but the clock)"
    adapter = "toy_inputs.adapter"
    capabilities = frozenset()
    option_names = ()


register(ToyEngine())
