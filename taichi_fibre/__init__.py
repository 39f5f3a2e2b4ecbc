"""taichi-fibre: virtual tensile tests of natural fibres with the discrete element method.

The public API (imported lazily, so ``import taichi_fibre`` is cheap)::

    import taichi_fibre as tf
    scn = tf.load_scenario("scenarios/unretted.yaml", ["fibre.length=30 mm"])
    res = tf.run(scn)                      # a Result; res.curve holds NumPy arrays
    many = tf.run_batch([scn, scn.with_overrides({"bond.modulus": 1.05e10})])

Also: ``tf.init`` (the one Taichi init; ``run`` calls it with the defaults
when needed), ``tf.scenario_from_dict``, ``tf.grid_calibration``,
``tf.solve_calibration``, ``tf.run_sweep``, ``tf.run_population``,
``tf.reproduce`` and ``tf.measure``; the types ``tf.Scenario``, ``tf.Result``
and ``tf.Curve``.
"""

__version__ = "0.1.0"

_API = {
    "init": ("taichi_fibre.engine.runtime", "init"),
    "load_scenario": ("taichi_fibre.scenario", "load_scenario"),
    "Scenario": ("taichi_fibre.scenario", "Scenario"),
    "run": ("taichi_fibre.runner", "run"),
    "run_batch": ("taichi_fibre.runner", "run_batch"),
    "Result": ("taichi_fibre.results", "Result"),
    "Curve": ("taichi_fibre.results", "Curve"),
    "grid_calibration": ("taichi_fibre.calibration", "grid"),
    "solve_calibration": ("taichi_fibre.calibration", "solve"),
    "run_sweep": ("taichi_fibre.sweep", "run_sweep"),
    "run_population": ("taichi_fibre.population", "run_population"),
    "reproduce": ("taichi_fibre.reproduce", "reproduce"),
    "measure": ("taichi_fibre.measure", "measure"),
}

__all__ = ["__version__", "scenario_from_dict", *_API]


def scenario_from_dict(data: dict, source: str = "<python>"):
    """A validated Scenario from a dict shaped like the YAML file (units as strings or SI numbers)."""
    from .scenario import validate

    return validate(data, source)


def __getattr__(name: str):
    if name in _API:
        import importlib

        module, attr = _API[name]
        return getattr(importlib.import_module(module), attr)
    raise AttributeError(f"module 'taichi_fibre' has no attribute {name!r}")
