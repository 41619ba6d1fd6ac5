"""The timing harness of the benchmark scripts (sweeps/): warm-up, repeats and medians in one
place, and the results of one script run as one pyperf JSON file.

A measurement is a list of wall-clock seconds (``time.perf_counter``) taken in this process,
so the compiled JAX programs stay warm between calls (``pyperf.Runner``, which re-spawns the
script in worker processes, would compile them again). The values become a ``pyperf.Run``
of a ``pyperf.Benchmark``; a :class:`Suite` gathers the benchmarks of one run of a script,
writes them as one ``pyperf.BenchmarkSuite`` file (``--json PATH``) with the machine and the
versions (pyperf's metadata: CPU model and count, OS, Python, date; and jax, jaxlib, numpy,
jaxplan, the JAX backend and devices) recorded once for the whole file, and prints a table
of the medians. Read the files with ``python -m pyperf stats FILE`` and compare two with
``python -m pyperf compare_to A B``.

    ap = argparse.ArgumentParser()
    timing.add_options(ap, repeats=5)          # --repeats N, --json PATH
    args = ap.parse_args()
    with timing.Suite.from_args(args, "my_bench"):
        m = timing.measure(lambda: jax.block_until_ready(fn(x)), name="fn", repeats=args.repeats)
        print(m.median)
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib.metadata
import os
import statistics
import sys
import time
from collections.abc import Callable, Iterable, Sequence
from typing import Any

import pyperf

#: The clock of every measurement (seconds; tests replace it).
timer: Callable[[], float] = time.perf_counter
#: The process CPU clock (all threads) of measurements with ``cpu=True``.
cpu_timer: Callable[[], float] = time.process_time

#: The packages whose versions each suite records (``<name>_version`` metadata).
VERSIONS = ("jax", "jaxlib", "numpy", "jaxplan")

_ACTIVE: list[Suite] = []


@dataclasses.dataclass
class Measurement:
    """The timings of one callable: ``values`` (seconds of the timed calls, in order),
    ``warmups`` (seconds of the warm-up calls; the first one compiles), ``cpu`` (process CPU
    seconds per timed call, when asked), ``result`` (what the last timed call returned) and
    ``metadata`` (its suite's, for :attr:`benchmark`)."""

    name: str
    values: list[float]
    warmups: list[float]
    cpu: list[float] | None
    result: Any
    metadata: dict = dataclasses.field(default_factory=dict)

    @property
    def benchmark(self) -> pyperf.Benchmark:
        """The values as a ``pyperf.Benchmark`` of one run."""
        return pyperf.Benchmark([_pyperf_run(self.name, self.values, self.warmups, self.metadata)])

    @property
    def median(self) -> float:
        """The median of :attr:`values` (seconds)."""
        return statistics.median(self.values)

    @property
    def cpu_median(self) -> float:
        """The median of :attr:`cpu` (process CPU seconds)."""
        if self.cpu is None:
            raise ValueError(f"{self.name}: measured without cpu=True")
        return statistics.median(self.cpu)

    @property
    def first(self) -> float | None:
        """Seconds of the first warm-up call (compilation included), ``None`` without warm-up."""
        return self.warmups[0] if self.warmups else None


def ratio(num: Sequence[float], den: Sequence[float]) -> float:
    """The median of the per-round ratios ``num[i] / den[i]`` (interleaved measurements, so
    a drifting load hits both sides of each ratio alike)."""
    return statistics.median(a / b for a, b in zip(num, den, strict=True))


def _pyperf_run(name: str, values: Sequence[float], warmups: Sequence[float], metadata: dict) -> pyperf.Run:
    # pyperf wants values > 0: a call under the clock's resolution counts as 1 ns
    return pyperf.Run(
        [max(v, 1e-9) for v in values],
        warmups=[(1, max(w, 0.0)) for w in warmups] or None,
        metadata={**metadata, "name": name, "unit": "second"},
        collect_metadata=False,
    )


def _finish(name, values, warmups, cpu, result, suite) -> Measurement:
    suite = suite if suite is not None else (_ACTIVE[-1] if _ACTIVE else None)
    if name is None:
        name = suite._unnamed() if suite is not None else "timing"
    meta = suite.metadata if suite is not None else {}
    m = Measurement(name, list(values), list(warmups), cpu, result, meta)
    if suite is not None:
        suite.add(m)
    return m


def _rounds(calls: dict[str, Callable[[], Any]], n: int, cpu: bool):
    """``n`` rounds, each calling every one of ``calls`` once in order: ``(seconds, CPU seconds,
    last results)``, each by key (the CPU lists empty unless ``cpu``)."""
    values = {k: [] for k in calls}
    cpus = {k: [] for k in calls}
    results = dict.fromkeys(calls)
    for _ in range(n):
        for k, f in calls.items():
            c0 = cpu_timer() if cpu else 0.0
            t0 = timer()
            results[k] = f()
            values[k].append(timer() - t0)
            if cpu:
                cpus[k].append(cpu_timer() - c0)
    return values, cpus, results


def measure(
    call: Callable[[], Any],
    *,
    name: str | None = None,
    repeats: int = 5,
    warmups: int = 1,
    warmup: Callable[[], Any] | None = None,
    cpu: bool = False,
    suite: Suite | None = None,
) -> Measurement:
    """Time ``repeats`` calls of ``call()`` after ``warmups`` warm-up calls (of ``warmup()``
    if given, else of ``call()``). ``call`` must block until its results are ready (wrap JAX
    calls in ``jax.block_until_ready``). The measurement joins ``suite`` (default: the
    innermost active :class:`Suite`, if any) as the benchmark ``name``."""
    w = _rounds({"warm": warmup or call}, warmups, False)[0]["warm"]
    values, cpus, results = _rounds({"call": call}, repeats, cpu)
    values, cpus, result = values["call"], (cpus["call"] if cpu else None), results["call"]
    return _finish(name, values, w, cpus, result, suite)


def interleave(
    calls: dict[str, Callable[[], Any]],
    *,
    repeats: int = 5,
    warmups: int = 1,
    cpu: bool = False,
    names: dict[str, str] | None = None,
    suite: Suite | None = None,
) -> dict[str, Measurement]:
    """Time several callables in interleaved rounds: ``warmups`` rounds untimed (compilation,
    caches), then ``repeats`` rounds, each calling every one of ``calls`` once in order, so
    that drift of the machine falls on all alike. ``{key: Measurement}``, the values of one
    round at the same index (:func:`ratio`). A measurement's benchmark is named by its key,
    or by ``names[key]`` (several keys of one name: one benchmark, a run per key)."""
    w = _rounds(calls, warmups, False)[0]
    values, cpus, results = _rounds(calls, repeats, cpu)
    names = names or {}
    return {
        k: _finish(names.get(k, k), values[k], w[k], cpus[k] if cpu else None, results[k], suite)
        for k in calls
    }


def record(
    name: str, values: Iterable[float], *, warmups: Iterable[float] = (), suite: Suite | None = None
) -> Measurement:
    """A measurement of seconds taken elsewhere (by a child process on its own clock, one
    fresh process per value): the same :class:`Measurement`, in the same suite."""
    return _finish(name, [float(v) for v in values], [float(v) for v in warmups], None, None, suite)


def _version(dist: str) -> str | None:
    try:
        return importlib.metadata.version(dist)
    except importlib.metadata.PackageNotFoundError:
        return None


def collect_metadata(**extra) -> dict:
    """The metadata of one run: pyperf's (CPU model and count, OS, Python, date, ...), the
    versions of :data:`VERSIONS`, the JAX backend and devices (when JAX is imported), and
    ``extra`` (strings or numbers)."""
    meta = dict(pyperf.Run([1.0], collect_metadata=True).get_metadata())
    meta.pop("name", None)
    for dist in VERSIONS:
        v = _version(dist)
        if v:
            meta[f"{dist}_version"] = v
    if "jax" in sys.modules:
        jax = sys.modules["jax"]
        meta["jax_backend"] = jax.default_backend()
        meta["jax_devices"] = ", ".join(sorted({f"{d.platform}:{d.device_kind}" for d in jax.devices()}))
        meta["jax_device_count"] = jax.device_count()
    meta["load_avg"] = " ".join(f"{x:.2f}" for x in os.getloadavg())
    meta.update({k: v for k, v in extra.items() if v is not None and v != ""})
    return meta


class Suite:
    """The measurements of one run of a script: a context manager under which
    :func:`measure`, :func:`interleave` and :func:`record` (and
    ``jaxplan_experiments.common.median_time``) add their benchmarks to it. On leaving it
    prints the table of medians (to ``stream``) and writes the pyperf file ``json_path``.

    The metadata is collected once, when the suite is made (:func:`collect_metadata`; JAX's
    devices once more at the end, should JAX be imported only by then), and every benchmark
    carries the same, so the file holds it once, at suite level."""

    def __init__(self, script: str, json_path: str | None = None, stream=None, **metadata):
        self.script = script
        self.json_path = json_path
        self.stream = stream
        self.extra = {"script": script, "command": " ".join([os.path.basename(sys.argv[0]), *sys.argv[1:]])}
        self.extra.update(metadata)
        self.metadata = collect_metadata(**self.extra)
        self.measurements: list[Measurement] = []
        self._count = 0

    @classmethod
    def from_args(cls, args: argparse.Namespace, script: str, stream=None, **metadata) -> Suite:
        """A suite writing to the ``--json`` path of :func:`add_options`'s parser."""
        return cls(script, getattr(args, "json", None), stream=stream, **metadata)

    def _unnamed(self) -> str:
        self._count += 1
        return f"timing {self._count}"

    def add(self, m: Measurement) -> None:
        self.measurements.append(m)

    def __enter__(self) -> Suite:
        _ACTIVE.append(self)
        return self

    def __exit__(self, *exc) -> None:
        _ACTIVE.remove(self)
        if exc[0] is None:
            self.finish()

    def benchmark_suite(self) -> pyperf.BenchmarkSuite:
        """The measurements as one ``pyperf.BenchmarkSuite``: one benchmark per name, one
        run per measurement of that name, the same metadata on every run."""
        if "jax" in sys.modules and "jax_backend" not in self.metadata:
            self.metadata = collect_metadata(**self.extra)
        benches: dict[str, pyperf.Benchmark] = {}
        for m in self.measurements:
            run = _pyperf_run(m.name, m.values, m.warmups, self.metadata)
            if m.name in benches:
                benches[m.name].add_run(run)
            else:
                benches[m.name] = pyperf.Benchmark([run])
        return pyperf.BenchmarkSuite(list(benches.values()))

    def table(self) -> str:
        """The medians, one line per benchmark."""
        if not self.measurements:
            return ""
        suite = self.benchmark_suite()
        names = suite.get_benchmark_names()
        width = max(len(n) for n in names)
        lines = [f"# timings ({self.script}): median of the values, count"]
        for b in suite.get_benchmarks():
            lines.append(f"#   {b.get_name():{width}s}  {b.format_value(b.median())}  ({b.get_nvalue()})")
        return "\n".join(lines)

    def write(self, path: str) -> None:
        """Write the suite as one pyperf JSON file (replacing one there)."""
        os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
        self.benchmark_suite().dump(path, replace=True)

    def finish(self) -> None:
        """Print the table of medians; write the file if a path was given."""
        text = self.table()
        if text:
            print(text, file=self.stream or sys.stdout, flush=True)
        if self.json_path and self.measurements:
            self.write(self.json_path)
            print(f"# pyperf results: {self.json_path}", file=self.stream or sys.stdout, flush=True)


def add_options(
    parser: argparse.ArgumentParser, repeats: int | None = 5, aliases: Sequence[str] = ()
) -> argparse.ArgumentParser:
    """The options every timing script shares: ``--repeats N`` (timed calls per measurement;
    left out when ``repeats`` is ``None``; ``aliases`` such as ``--rounds`` name it too) and
    ``--json PATH`` (the pyperf file of the run)."""
    if repeats is not None:
        parser.add_argument(
            "--repeats",
            *aliases,
            dest="repeats",
            type=int,
            default=repeats,
            help=f"timed calls (rounds) per measurement, after the warm-up (default {repeats})",
        )
    parser.add_argument(
        "--json",
        metavar="PATH",
        default=None,
        help="write the timings as one pyperf JSON file (python -m pyperf stats / compare_to read it)",
    )
    return parser
