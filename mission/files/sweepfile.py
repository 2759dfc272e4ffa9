"""Sweep files: one mission and the values to run it with, as a grid, random draws and seeds.

A sweep file (TOML) names a ``mission`` (a path relative to the sweep file, or the name
of an example in ``mission/examples``), the ``model`` to run it on (``ideal`` or
``vehicles``) and what varies, each by a dotted path into the mission file:

- ``[axes]``: a grid. ``"event.sigma" = [1.0, 2.4, 5.0]``, or ``{start, stop, num}`` for
  a linear range, ``{start, stop, num, log = true}`` for a logarithmic one. An agent is
  reached by its id (``"agents.3.x"``), any other array by its index from 0.
- ``[random]``: Monte Carlo. ``count = N`` draws, and per path ``{uniform = [a, b]}`` or
  ``{normal = [mu, sd]}``.
- ``repeat = K``: every point with K seeds.

The sweep's ``seed`` seeds every draw. Each run is a complete mission, validated as a
mission file is (:func:`mission.files.missionfile.mission_from_data`); a run that fails is kept
as invalid, with the message. A problem with the sweep file itself is a
:class:`SweepError` naming its field, e.g. ``sweep.toml: axes."event.sigmaa": ...``.
"""

from __future__ import annotations

import copy
import itertools
import math
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from mission.files.bounds import SWEEP, bound_for_path
from mission.files.missionfile import Mission, MissionError, examples_dir, mission_from_data
from mission.files.tomlfile import (
    NO_DEFAULT,
    Invalid,
    Table,
    TomlTable,
    check_number,
    describe,
    read_text,
    read_toml,
    reported_as,
    shorten,
    toml_key,
)

if TYPE_CHECKING:
    from mission.protocols.base import Protocol

MODELS = ("ideal", "vehicles")  #: a sweep file's ``model`` values
DISTRIBUTIONS = ("uniform", "normal")  #: the distributions of ``[random]``
#: Upper bounds of our choosing, so that a typo (num = 1e9) is refused with its field.
MAX_VALUES = 10_000  #: values of one axis, draws of ``[random]``, seeds of ``repeat``
MAX_RUNS = 1_000_000  #: runs of one sweep
_SEED_LIMIT = 2**31  # repeat's seeds are drawn from [0, 2**31)
REPORT_EVERY = 1000  #: runs made between two reports to :meth:`Sweep.runs`'s ``made``


class SweepError(MissionError):
    """A sweep file that cannot be used; ``str()`` is ``f"{source}: {field}: {problem}"``."""


@dataclass(frozen=True)
class Axis:
    """One ``[axes]`` entry: the dotted path and its values in file order."""

    path: str
    values: tuple[Any, ...]  # Any: what a mission file's field takes, of its type
    log: bool = False  #: a logarithmic range (figures draw it on a log scale)


@dataclass(frozen=True)
class Draw:
    """One ``[random]`` entry: the dotted path and the distribution its values come from."""

    path: str
    distribution: str  #: ``uniform`` (parameters a, b) or ``normal`` (mu, sd)
    parameters: tuple[float, float]


@dataclass(frozen=True)
class Run:
    """One mission to run: a point of the grid, one draw and one seed.

    ``mission`` is ``None`` when the values make an invalid mission; ``invalid`` then
    says why, as a mission file's error would.
    """

    index: int  #: position in :meth:`Sweep.runs`, the order of results.csv
    values: dict[str, Any]  #: dotted path → value, the axes' then the draws' (Any: each field's type)
    seed: int  #: the mission's seed in this run
    mission: Mission | None
    invalid: str | None = None


@dataclass(frozen=True)
class Sweep:
    """A validated sweep file and the mission it varies."""

    source: str
    mission_source: str  #: the mission file's path
    mission_data: TomlTable  #: the mission file as TOML data, which every run copies
    base: Mission  #: the mission file as it is
    model: str
    seed: int
    repeat: int
    count: int  #: draws of ``[random]``, 0 without it
    axes: tuple[Axis, ...]
    draws: tuple[Draw, ...]
    description: str = ""

    @property
    def paths(self) -> tuple[str, ...]:
        """Every dotted path the sweep sets: the axes' then the draws', in file order."""
        return tuple(a.path for a in self.axes) + tuple(d.path for d in self.draws)

    @property
    def dimensions(self) -> tuple[Axis, ...]:
        """The axes with more than one value (an axis of one value only sets it)."""
        return tuple(a for a in self.axes if len(a.values) > 1)

    @property
    def size(self) -> int:
        """How many runs the sweep has."""
        return math.prod(len(a.values) for a in self.axes) * max(self.count, 1) * self.repeat

    def seeds(self) -> list[int] | None:
        """The K seeds of ``repeat = K`` (K > 1), the same at every point, so that points
        differ by their values alone; ``None`` when each run keeps its mission's seed."""
        if self.repeat == 1:
            return None
        rng = np.random.default_rng(np.random.SeedSequence(self.seed).spawn(2)[1])
        return [int(s) for s in rng.choice(_SEED_LIMIT, size=self.repeat, replace=False)]

    def drawn(self) -> dict[str, list[float]]:
        """Each ``[random]`` path's ``count`` values; a path's values do not depend on the
        paths after it, and every grid point gets the same draws."""
        rng = np.random.default_rng(np.random.SeedSequence(self.seed).spawn(2)[0])
        out = {}
        for d in self.draws:
            sample = rng.uniform if d.distribution == "uniform" else rng.normal
            out[d.path] = [float(v) for v in sample(*d.parameters, size=self.count)]
        return out

    def runs(self, made: Callable[[int], None] | None = None) -> list[Run]:
        """Every run, in order: grid points (the first axis slowest), then draws, then seeds.
        Each is a mission made and validated here (a quarter of a millisecond each):
        ``made(n)`` is told every :data:`REPORT_EVERY` runs how many are made so far."""
        drawn = self.drawn()
        draws = [{p: v[n] for p, v in drawn.items()} for n in range(self.count)] or [{}]
        seeds = self.seeds()
        out: list[Run] = []
        for grid in itertools.product(*(a.values for a in self.axes)):
            for draw in draws:
                values = dict(zip((a.path for a in self.axes), grid)) | draw
                for seed in seeds if seeds else [None]:
                    out.append(self._run(len(out), values, seed))
                    if made is not None and len(out) % REPORT_EVERY == 0:
                        made(len(out))
        return out

    def _run(self, index: int, values: dict[str, object], seed: int | None) -> Run:
        data = copy.deepcopy(self.mission_data)
        for path, value in values.items():
            set_path(data, path, value)
        if seed is not None:
            data["seed"] = seed
        run_seed = data.get("seed", 0)
        try:
            mission = mission_from_data(data, self.mission_source)
        except MissionError as error:
            return Run(index, values, run_seed, None, str(error))
        return Run(index, values, mission.seed, mission)


class PathError(ValueError):
    """A dotted path that leads nowhere in a mission's TOML data."""


def set_path(data: TomlTable, path: str, value: object) -> str:
    """Set ``path`` (``"event.sigma"``, ``"agents.3.x"``) in mission TOML ``data`` to ``value``.

    Missing tables on the way are made (``"network.loss_probability"`` in a mission
    without ``[network]``); an agent is found by its id, another array's entry by its
    index. Returns the field as a mission file's errors name it (``agents[2].x``).
    Raises :class:`PathError` where the path cannot go.
    """
    parts = path.split(".")
    if any(not part for part in parts):
        raise PathError(f"not a dotted path: {path!r}")
    node: Any = data  # Any: a table, an array or a value on the way down, as isinstance finds
    field = ""
    for n, part in enumerate(parts):
        last = n == len(parts) - 1
        if isinstance(node, dict):
            field = f"{field}.{toml_key(part)}" if field else toml_key(part)
            if last:
                node[part] = copy.deepcopy(value)
            else:
                node = node.setdefault(part, {})
            continue
        if not isinstance(node, list):
            raise PathError(f"{field} is a {describe(node).split()[0]}, not a table or an array")
        agents: object = data.get("agents")  # object: `node is` a value of type Any | None would narrow node to it
        if node is agents:
            ids = [a.get("id") for a in node if isinstance(a, dict)]
            if not part.isdigit() or int(part) not in ids:
                raise PathError(f"no agent with id {part} (ids: {', '.join(map(str, ids))})")
            index = ids.index(int(part))
        else:
            if not part.isdigit() or int(part) >= len(node):
                raise PathError(f"{field} has no entry {part} (indices 0 to {len(node) - 1})")
            index = int(part)
        field = f"{field}[{index}]"
        if last:
            node[index] = copy.deepcopy(value)
        else:
            node = node[index]
    return field


def _within(field: str, outer: str) -> bool:
    """``field`` is ``outer`` or lies inside it."""
    return field == outer or field.startswith((outer + ".", outer + "["))


def check_path(sweep_data: TomlTable, source: str, path: str, trial: object) -> None:
    """Fail unless ``path`` has a place in the mission ``sweep_data``: setting it to
    ``trial`` must not make the mission reject the path itself as unknown or unused (a
    bad value is the run's business, not the path's)."""
    data = copy.deepcopy(sweep_data)
    field = set_path(data, path, trial)
    try:
        mission_from_data(data, source)
    except MissionError as error:
        if error.misplaced and _within(field, error.field):
            raise PathError(f"not in the mission: {error.field}: {error.problem}") from None


# --- reading -----------------------------------------------------------------


def load_sweep(path: str | os.PathLike[str]) -> Sweep:
    """Read and validate the sweep file at ``path`` and the mission it names."""
    source = os.fspath(path)
    with reported_as(SweepError, source):
        text = read_text(path)
    return parse_sweep(text, source, Path(path).parent)


def parse_sweep(text: str, source: str = "<string>", directory: str | os.PathLike[str] = ".") -> Sweep:
    """Validate the sweep file contents ``text``; its mission path is relative to ``directory``."""
    with reported_as(SweepError, source):
        return _sweep(Table(read_toml(text)), source, Path(directory))


def resolve_mission(name: str, directory: Path) -> Path:
    """The mission file a sweep names: ``directory / name`` if it is a file, else the
    example ``name`` (with or without ``.toml``)."""
    path = directory / name
    if path.is_file():
        return path
    example = examples_dir() / f"{name.removesuffix('.toml')}.toml"
    if os.sep not in name and "/" not in name and example.is_file():
        return example
    names = ", ".join(sorted(p.stem for p in examples_dir().glob("*.toml")))
    raise Invalid("mission", f"no file {path} and no example named {name!r} (examples: {names})")


def _sweep(top: Table, source: str, directory: Path) -> Sweep:
    description = top.string("description", "")
    mission_path = resolve_mission(top.string("mission"), directory)
    model = top.string("model", choices=MODELS)
    seed = top.integer("seed", 0, bound=SWEEP["seed"])
    repeat = top.integer("repeat", 1, bound=SWEEP["repeat"])
    axes_table = top.table("axes", required=False)
    random_table = top.table("random", required=False)
    top.done()

    mission_source = os.fspath(mission_path)
    try:
        with reported_as(MissionError, mission_source):
            mission_data = read_toml(read_text(mission_path))
        base = mission_from_data(mission_data, mission_source)
    except MissionError as e:
        raise Invalid("mission", str(e)) from None

    axes = _axes(axes_table, base.protocol) if axes_table is not None else ()
    count, draws = _random(random_table, base.protocol) if random_table is not None else (0, ())
    for table, entries in ((axes_table, axes), (random_table, draws)):
        for entry in entries:
            trial = entry.values[0] if isinstance(entry, Axis) else entry.parameters[0]
            try:
                check_path(mission_data, mission_source, entry.path, trial)
            except PathError as e:
                assert table is not None  # entries come from a table that is there
                raise Invalid(table.field(entry.path), str(e)) from None
    if any(d.path == "seed" for d in draws):
        assert random_table is not None  # draws come from [random]
        raise Invalid(random_table.field("seed"), "seeds are not drawn: give repeat = K, or a seed axis")
    if repeat > 1 and any(a.path == "seed" for a in axes):
        raise Invalid("repeat", "repeat draws the seeds, and the axis \"seed\" sets them: keep one")
    sweep = Sweep(source, mission_source, mission_data, base, model, seed, repeat, count, axes, draws, description)
    if not axes and not draws and repeat == 1:
        raise Invalid("axes", "missing: nothing varies (give [axes], [random] or repeat = K)")
    if sweep.size > MAX_RUNS:
        sizes = [str(len(a.values)) for a in axes] + [str(n) for n in (count, repeat) if n > 1]
        raise Invalid("axes" if axes else "random", f"{' × '.join(sizes)} = {sweep.size} runs, more than {MAX_RUNS}")
    return sweep


def _axes(t: Table, protocol: Protocol) -> tuple[Axis, ...]:
    axes = tuple(t.read(path, NO_DEFAULT, _axis, path=path) for path in t.names())
    t.done()
    if not axes:
        raise Invalid(t.path, "empty: give at least one dotted path")
    for axis in axes:
        _within_field(axis.values, t.field(axis.path), axis.path, protocol)
    return axes


def _within_field(values: tuple[object, ...], field: str, path: str, protocol: Protocol) -> None:
    """Fail on the first value an axis gives a mission number that is out of its range
    (:func:`mission.files.bounds.bound_for_path`, the base mission's ``protocol`` for its own
    table): a value one typed is checked at once, before any run is made."""
    bound = bound_for_path(path, protocol)
    if bound is None:
        return
    for n, value in enumerate(values):
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            problem = bound.problem(float(value))
            if problem is not None:
                raise Invalid(f"{field}[{n}]", f"{path} {problem}")


def _axis(value: object, field: str, path: str) -> Axis:
    """A list of values, or a linear or logarithmic range."""
    if isinstance(value, list):
        if not value:
            raise Invalid(field, "must not be empty")
        if len(value) > MAX_VALUES:
            raise Invalid(field, f"{len(value)} values, more than {MAX_VALUES}")
        return Axis(path, tuple(value))
    if not isinstance(value, dict):
        raise Invalid(field, f"expected an array of values or {{start, stop, num}}, got {describe(value)}")
    if not {"start", "stop", "num"} & set(value):
        raise Invalid(field, "expected an array of values or {start, stop, num}, got a table; "
                       'a dotted path must be quoted: "event.sigma" = ...')
    t = Table(value, field)
    log = t.boolean("log", False)
    bounds = {"gt": 0} if log else {}
    start = t.number("start", bound=SWEEP["axes.*.start"], **bounds)
    stop = t.number("stop", bound=SWEEP["axes.*.stop"], **bounds)
    num = t.integer("num", bound=SWEEP["axes.*.num"])
    t.done()
    points = np.geomspace(start, stop, num) if log else np.linspace(start, stop, num)
    values = [float(f"{v:.12g}") for v in points]  # 0.1 · 3 is 0.3 here, as a person wrote it
    if not log and all(isinstance(v, int) for v in (value["start"], value["stop"])) and all(
        v.is_integer() for v in values
    ):
        values = [int(v) for v in values]
    return Axis(path, tuple(values), log)


def _random(t: Table, protocol: Protocol) -> tuple[int, tuple[Draw, ...]]:
    count = t.integer("count", bound=SWEEP["random.count"])
    paths = [path for path in t.names() if path != "count"]
    draws = tuple(t.read(path, NO_DEFAULT, _draw, path=path, protocol=protocol) for path in paths)
    t.done()
    if not draws:
        raise Invalid(t.path, "no path to draw: give e.g. \"agents.1.x\" = {uniform = [-1, 1]}")
    return count, draws


def _draw(value: object, field: str, path: str, protocol: Protocol) -> Draw:
    """``{uniform = [a, b]}`` with a < b, or ``{normal = [mu, sd]}`` with sd > 0."""
    usage = "expected {uniform = [a, b]} or {normal = [mu, sd]}"
    if not isinstance(value, dict) or len(value) != 1 or next(iter(value)) not in DISTRIBUTIONS:
        raise Invalid(field, f"{usage}, got {describe(value)}")
    (name, parameters), = value.items()
    inner = f"{field}.{name}"
    if not isinstance(parameters, list) or len(parameters) != 2:
        raise Invalid(inner, f"expected two numbers, got {describe(parameters)}")
    first, second = (check_number(p, f"{inner}[{n}]", SWEEP[f"random.*.{name}[]"]) for n, p in enumerate(parameters))
    if name == "uniform" and not first < second:
        raise Invalid(inner, f"expected a < b, got [{shorten(repr(first))}, {shorten(repr(second))}]")
    if name == "normal" and not second > 0:
        raise Invalid(f"{inner}[1]", f"must be > 0, got {shorten(repr(second))}")
    if name == "uniform":  # draws from it all lie within; a normal's tails make runs beyond invalid ones
        _within_field((first, second), inner, path, protocol)
    return Draw(path, name, (first, second))
