"""Consensus protocols by name: the registry.

A mission file's ``protocol`` is one of

- a protocol's name: one of the thesis's five (:data:`BUILT_IN`), or one an installed
  package registers under the entry-point group ``concord.protocols`` (:data:`ENTRY_POINTS`);
- ``"package.module:Name"``: the class ``Name`` of a module Python can import;
- ``"./file.py:Name"`` (or an absolute path): the class ``Name`` in that file, a relative
  path being relative to the mission file's folder; as for a script, the modules beside
  the file import by name (its folder is put at the end of ``sys.path``).

The class must meet the contract of :mod:`mission.protocols.base` (:func:`load` says what
it misses). Loading a module runs its code, with the user's rights: a mission file from
someone else is code from someone else. :func:`source` says where a class came from,
:func:`by_id` finds a loaded or installed protocol by the number its setups carry on the
wire, and :func:`fault` tells an error a plug-in's own code raised from one of Concord's,
so that the edges say it in one line instead of a traceback.
"""

from __future__ import annotations

import dataclasses
import hashlib
import importlib
import importlib.util
import inspect
import os
import re
import sys
import zlib
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path
from types import ModuleType
from typing import Any, cast

from mission.protocols.base import AsynchronousProtocol, Protocol, SynchronousProtocol
from mission.protocols.parts import MAX_VALUES

__all__ = ["AsynchronousProtocol", "Protocol", "SynchronousProtocol", "BUILT_IN", "ENTRY_POINTS",
           "ProtocolError", "Source", "load", "source", "protocol_id", "by_id", "catalogue", "code_files", "fault"]

#: The thesis's protocols, by name, and where their classes are.
BUILT_IN: dict[str, str] = {
    "sampled-first-order": "mission.protocols.sampled:FirstOrder",
    "sampled-second-order": "mission.protocols.sampled:SecondOrder",
    "event-triggered": "mission.protocols.event_triggered:EventTriggered",
    "heterogeneous-lqr": "mission.protocols.heterogeneous:LqrAveraging",
    "heterogeneous-ismc": "mission.protocols.heterogeneous:IsmcAveraging",
}
ENTRY_POINTS = "concord.protocols"  #: the entry-point group installed packages register protocols under
#: a mission file's own keys, which no protocol's table may take
RESERVED_TABLES = frozenset({"name", "description", "protocol", "duration_s", "seed", "tolerance_m", "agents",
                             "topology", "network"})
_NAME = re.compile(r"[a-z][a-z0-9]*(-[a-z0-9]+)*")
_MODULE_SPEC = re.compile(r"[A-Za-z_][\w.]*:[A-Za-z_]\w*")


class ProtocolError(ValueError):
    """A ``protocol`` that names nothing usable; the text says what and why."""


@dataclass(frozen=True)
class Source:
    """Where a protocol class came from: ``spec`` loads it again in any process (a name,
    ``package.module:Name`` or an absolute ``/path/file.py:Name``), ``origin`` says it to a
    person, ``file`` is the file it was read from (None for a built-in one)."""

    spec: str
    origin: str
    file: str | None = None


_sources: dict[type[Protocol], Source] = {}
_by_file: dict[str, ModuleType] = {}  #: file path → its module, loaded once


def protocol_id(name: str) -> int:
    """The number a setup carries for protocol ``name``: its CRC-32, never 0 (0 ends a mission)."""
    return zlib.crc32(name.encode()) or 1


def _entry_points() -> dict[str, metadata.EntryPoint]:
    found: dict[str, metadata.EntryPoint] = {}
    for point in metadata.entry_points(group=ENTRY_POINTS):
        found.setdefault(point.name, point)
    return found


def load(spec: str, relative_to: str | os.PathLike[str] | None = None) -> type[Protocol]:
    """The protocol class ``spec`` names (see the module docstring); a file's path is taken
    relative to the folder ``relative_to`` (the mission file's). :class:`ProtocolError` if
    it names nothing, does not import, or is not a protocol."""
    if not isinstance(spec, str) or not spec.strip():
        raise ProtocolError("expected a protocol's name, package.module:Name or ./file.py:Name")
    if spec in BUILT_IN:
        return _checked(_import(BUILT_IN[spec], spec), Source(spec, "built in"))
    if ":" not in spec:
        points = _entry_points()
        if spec not in points:
            known = ", ".join([*BUILT_IN, *sorted(points)])
            raise ProtocolError(f"no protocol {spec!r} (built in or installed: {known}; or name a class as "
                                "package.module:Name or ./file.py:Name)")
        point = points[spec]
        dist = f"{point.dist.name} {point.dist.version}" if point.dist is not None else "an installed package"
        cls = _import(point.value, spec, f"{dist}, entry point {spec}")
        return _checked(cls, Source(point.value, f"{dist} (entry point {ENTRY_POINTS}: {spec})"), registered=spec)
    where, _, name = spec.rpartition(":")
    if where.endswith(".py") or "/" in where or os.sep in where:
        path = Path(where).expanduser()
        if not path.is_absolute():
            path = Path(relative_to or ".") / path
        path = path.resolve()
        return _checked(_from_file(path, name, spec), Source(f"{path}:{name}", str(path), str(path)))
    if not _MODULE_SPEC.fullmatch(spec):
        raise ProtocolError(f"{spec!r}: expected package.module:Name or ./file.py:Name")
    return _checked(_import(spec, spec), Source(spec, f"module {where}"))


def _import(target: str, spec: str, what: str | None = None) -> object:
    module_name, _, name = target.partition(":")
    try:
        module = importlib.import_module(module_name)
    except (Exception, SystemExit) as error:
        raise ProtocolError(f"{spec}: importing {what or module_name} failed: {_error(error)}") from None
    return _attribute(module, name, what or f"module {module_name}")


def _from_file(path: Path, name: str, spec: str) -> object:
    if not path.is_file():
        raise ProtocolError(f"{spec}: no file {path}" + ("" if Path(spec.rpartition(':')[0]).is_absolute()
                                                          else " (a path is taken from the mission file's folder)"))
    key = str(path)
    module = _by_file.get(key)
    if module is None:
        module_name = "concord_protocol_" + hashlib.sha256(key.encode()).hexdigest()[:16]
        loader = importlib.util.spec_from_file_location(module_name, path)
        if loader is None or loader.loader is None:
            raise ProtocolError(f"{spec}: {path} is not a Python file")
        module = importlib.util.module_from_spec(loader)
        sys.modules[module_name] = module  # dataclasses look the module up while the class is made
        if str(path.parent) not in sys.path:  # as for a script: the modules beside it import (last: none shadows)
            sys.path.append(str(path.parent))
        try:
            loader.loader.exec_module(module)
        except (Exception, SystemExit) as error:
            del sys.modules[module_name]
            raise ProtocolError(f"{spec}: importing {path} failed: {_error(error)}") from None
        _by_file[key] = module
    return _attribute(module, name, str(path))


def _error(error: BaseException) -> str:
    where = ""
    tb = error.__traceback__
    while tb is not None and tb.tb_next is not None:
        tb = tb.tb_next
    if isinstance(error, SyntaxError) and error.lineno:
        where = f" (line {error.lineno})"
    elif tb is not None:
        where = f" ({Path(tb.tb_frame.f_code.co_filename).name}, line {tb.tb_lineno})"
    return f"{type(error).__name__}: {error}{where}"


def _attribute(module: ModuleType, name: str, where: str) -> object:
    if not hasattr(module, name):
        classes = sorted(n for n, v in vars(module).items()
                         if inspect.isclass(v) and issubclass(v, Protocol) and v.__module__ == module.__name__)
        has = f" (it has {', '.join(classes)})" if classes else ""
        raise ProtocolError(f"{where} has no {name}{has}")
    return getattr(module, name)


def _checked(cls: object, where: Source, registered: str | None = None) -> type[Protocol]:
    """``cls`` if it meets the contract (remembering where it came from), else why not."""
    known = _sources.get(cls) if isinstance(cls, type) else None
    if known is not None:
        return cast("type[Protocol]", cls)  # a key of _sources
    label = f"{getattr(cls, '__name__', repr(cls))} ({where.origin})"
    if not (inspect.isclass(cls) and issubclass(cls, (SynchronousProtocol, AsynchronousProtocol))):
        what = "a class" if inspect.isclass(cls) else type(cls).__name__
        raise ProtocolError(f"{label} is not a protocol: it is {what}, not a class deriving from "
                            "mission.protocols.SynchronousProtocol or AsynchronousProtocol")
    problems = _contract_problems(cls, where, registered)
    if problems:
        raise ProtocolError(f"{label} does not meet the protocol contract: " + "; ".join(problems))
    _sources[cls] = where
    return cls


def _contract_problems(cls: type[Protocol], where: Source, registered: str | None) -> list[str]:
    problems = []
    name = getattr(cls, "name", None)
    if not isinstance(name, str) or not _NAME.fullmatch(name):
        problems.append(f"its name {name!r} is not lower-case words joined by '-' (name = \"my-protocol\")")
    elif name in BUILT_IN and where.origin != "built in":
        problems.append(f"its name {name!r} is a built-in protocol's")
    elif registered is not None and name != registered:
        problems.append(f"its name {name!r} is not the {registered!r} it is registered under")
    table = cls.table
    if table is not None and (not isinstance(table, str) or not re.fullmatch(r"[A-Za-z0-9_-]+", table)):
        problems.append(f"its table {table!r} is not a bare TOML key")
    elif table in RESERVED_TABLES:
        problems.append(f"its table {table!r} is a mission file's own key")
    abstract = sorted(getattr(cls, "__abstractmethods__", ()))
    if abstract:
        problems.append(f"it does not implement {', '.join(abstract)}")
    # typeshed declares no __dataclass_params__, which every dataclass has
    if not dataclasses.is_dataclass(cls) or not cls.__dataclass_params__.frozen:  # type: ignore[attr-defined]
        problems.append("it is not a frozen dataclass (@dataclass(frozen=True))")
    else:
        bare = [f.name for f in dataclasses.fields(cls) if "concord" not in f.metadata]
        if bare:
            problems.append(f"field {', '.join(bare)} is no parameter (declare it with number(), integer(), "
                            "integers() or per_agent())")
        if cls.parameters() and table is None:
            problems.append("it has parameters but no table to read them from")
    for attr in ("exchanged", "common"):
        values = getattr(cls, attr, ())
        if len(values) > MAX_VALUES:
            problems.append(f"{attr} has {len(values)} values, more than the {MAX_VALUES} a message carries")
    if cls.synchronous and len(getattr(cls, "exchanged", ())) < 2:
        problems.append("exchanged must begin with the two position components (\"x\", \"y\")")
    return problems


def source(cls: type[Protocol]) -> Source:
    """Where ``cls`` was loaded from: :func:`load` must have loaded it, unless it is a built-in
    one (which a test may make without the registry)."""
    if cls not in _sources and BUILT_IN.get(getattr(cls, "name", "")) == f"{cls.__module__}:{cls.__qualname__}":
        load(cls.name)
    return _sources[cls]


def by_id(number: int) -> type[Protocol] | None:
    """The protocol a setup's ``protocol`` number names: a built-in, an installed or an
    already loaded one (None if none is, or it does not load)."""
    for cls in list(_sources):
        if protocol_id(cls.name) == number:
            return cls
    for name in [*BUILT_IN, *_entry_points()]:
        if protocol_id(name) == number:
            try:
                return load(name)
            except ProtocolError:
                return None
    return None


_CONCORD = Path(__file__).resolve().parents[2]  #: the folder holding mission/, sitl/, gcs/, concord/
_OURS = tuple(str(_CONCORD / package) + os.sep for package in ("mission", "sitl", "gcs", "concord"))


def code_files(cls: type[Protocol]) -> list[str]:
    """The files of a plug-in protocol's own code: the file of its class and of each class it
    derives from outside Concord and, for one read from a file, the modules beside that
    file it imported by name (none for a built-in one)."""
    if cls.name in BUILT_IN:
        return []
    files: list[str] = []
    for base in cls.__mro__:
        try:
            file = inspect.getsourcefile(base)
        except TypeError:  # a built-in type
            continue
        if file is not None and not os.path.realpath(file).startswith(_OURS):
            files.append(os.path.realpath(file))
    where = _sources[cls].file if cls in _sources else None
    if where is not None:
        folder = os.path.dirname(where)
        for module in list(sys.modules.values()):
            file = getattr(module, "__file__", None)
            if isinstance(file, str) and os.path.dirname(os.path.realpath(file)) == folder:
                files.append(os.path.realpath(file))
    return sorted(set(files))


def _plug_in_files() -> dict[str, str]:
    """Every loaded plug-in's code files, with the protocol's name."""
    return {file: cls.name for cls in list(_sources) for file in code_files(cls)}


def fault(error: BaseException) -> str | None:
    """``error`` in one line if a plug-in protocol's own code raised it (the last frame of
    its traceback in a plug-in's file names the line), else None: an error in Concord's
    own code keeps its traceback."""
    files = _plug_in_files()
    found = None
    tb = error.__traceback__
    while tb is not None:
        file = os.path.realpath(tb.tb_frame.f_code.co_filename)
        if file in files:
            found = (files[file], Path(file).name, tb.tb_lineno, tb.tb_frame.f_code.co_name)
        tb = tb.tb_next
    if found is None:
        return None
    name, file, line, function = found
    text = " ".join(str(error).split())
    text = text if len(text) <= 300 else text[:297] + "..."
    where = f"{file}, line {line}, in {function}"
    return f"protocol {name} failed in its own code: {type(error).__name__}: {text} ({where})"


@dataclass(frozen=True)
class Listing:
    """One protocol ``concord mission protocols`` lists (``problem``: why it does not load)."""

    name: str
    source: Source | None
    cls: type[Protocol] | None = None
    problem: str | None = None


def catalogue() -> list[Listing]:
    """Every built-in and installed protocol, loaded (or why not), built-in ones first."""
    out = []
    for name in [*BUILT_IN, *sorted(n for n in _entry_points() if n not in BUILT_IN)]:
        try:
            cls = load(name)
            out.append(Listing(name, source(cls), cls))
        except ProtocolError as error:
            out.append(Listing(name, None, None, str(error)))
    return out


def rebuild(spec: str, values: dict[str, Any]) -> Protocol:  # Any: each field's value, of its own type
    """A protocol instance unpickled: its class loaded again by ``spec``, with ``values``."""
    return load(spec)(**values)
