"""taichi-fibre: virtual tensile tests of natural fibres with the discrete element method.

The public API (imported lazily, so ``import taichi_fibre`` is cheap)::

    import taichi_fibre as tf
    scn = tf.load_scenario("scenarios/unretted.yaml", ["fibre.length=30 mm"])
    res = tf.run(scn)                      # a Result; res.curve holds NumPy arrays
    many = tf.run_batch([scn, scn.with_overrides({"bond.modulus": 1.05e10})])
    done = tf.run(scn, out="results/unretted", vtk=True)   # the folder `fibre run --vtk` writes, an Outcome

Every command of ``fibre`` is a function of ``tf.commands``: ``run``,
``show``, ``calibrate``, ``sweep``, ``population``, ``reproduce``,
``measure``, ``animate`` and ``init`` (the scenario wizard), the first three
also as ``tf.run``, ``tf.show`` and ``tf.calibrate``. Without ``out`` each
computes and returns its result; with ``out`` it writes the results folder
as the command does and returns an ``Outcome``. Also: ``tf.init`` (the one
Taichi init; the commands call it with the defaults when needed),
``tf.scenario_from_dict``, and the studies themselves,
``tf.grid_calibration``, ``tf.solve_calibration``, ``tf.run_sweep``,
``tf.run_population``, ``tf.reproduce`` and ``tf.measure``; the types
``tf.Scenario``, ``tf.Result``, ``tf.Curve`` and ``tf.Outcome``.
"""

__version__ = "0.1.0"

_API = {
    "init": ("taichi_fibre.engine.runtime", "init"),
    "load_scenario": ("taichi_fibre.scenario", "load_scenario"),
    "Scenario": ("taichi_fibre.scenario", "Scenario"),
    "run_batch": ("taichi_fibre.runner", "run_batch"),
    "Result": ("taichi_fibre.results", "Result"),
    "Curve": ("taichi_fibre.results", "Curve"),
    "grid_calibration": ("taichi_fibre.calibration", "grid"),
    "solve_calibration": ("taichi_fibre.calibration", "solve"),
    "run_sweep": ("taichi_fibre.sweep", "run_sweep"),
    "run_population": ("taichi_fibre.population", "run_population"),
    "reproduce": ("taichi_fibre.reproduction", "reproduce"),
    "measure": ("taichi_fibre.lab", "measure"),
    "commands": ("taichi_fibre.commands", None),
    "run": ("taichi_fibre.commands", "run"),
    "show": ("taichi_fibre.commands", "show"),
    "calibrate": ("taichi_fibre.commands", "calibrate"),
    "Outcome": ("taichi_fibre.commands", "Outcome"),
}

__all__ = ["__version__", "scenario_from_dict", *_API]


def scenario_from_dict(data: dict, source: str = "<python>"):
    """A validated Scenario from a dict shaped like the YAML file (units as strings or SI numbers)."""
    from .scenario import validate

    return validate(data, source)


def __dir__() -> list[str]:
    """The public API with the module's own names (tab completion in a notebook)."""
    return sorted({*globals(), *_API})


def __getattr__(name: str):
    if name in _API:
        import importlib

        module, attr = _API[name]
        module = importlib.import_module(module)
        return module if attr is None else getattr(module, attr)
    raise AttributeError(f"module 'taichi_fibre' has no attribute {name!r}")
