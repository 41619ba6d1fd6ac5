"""A property-based fuzz suite of the native kernels against their pure-JAX twins.

Every kernel of ``jaxplan/native`` (exact A*, the concave closing, the fusion's path stage,
the least clearance, the APF / fusion rollouts in their scalar form and each vector form the
CPU has (8 and 16 lanes), and the hybrid planner end to end) runs on the same drawn inputs on both backends, and every output
field must have the same bits (NaN-aware), or, where the docs allow the buffers to differ
(path-stage parameters that ``hybrid.prepare`` refuses), the same status.

* :mod:`fuzz.case`: a case (one kernel, its static options, its input arrays) and its
  ``.npz`` file;
* :mod:`fuzz.maps`: the maps (every generator of :mod:`jaxplan.maps`, the built-in scenario,
  cases and sample, walls with doors, diagonal walls with clutter, zigzag mazes ...);
* :mod:`fuzz.draw`: the hypothesis strategies that draw cases, per kernel and layer;
* :mod:`fuzz.kernels`: both backends of each kernel on a case, and the comparison;
* :mod:`fuzz.child`: the child process that runs cases (and replays a saved one);
* :mod:`fuzz.pool`: the parent's side: cases to a child over a pipe, a crash or a hang
  caught, the case saved with a replay command, the child restarted.

Layers: a fast slice in the default suite and the long run behind the ``slow`` marker
(``tests/test_fuzz.py``), and a night's run (``sweeps/fuzz_night.py``).
"""
