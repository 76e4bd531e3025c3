"""gasfx from Python: graphs, simulations and their fields as NumPy arrays.

A thin layer over the same Rust executor the ``gasfx`` command line runs: a graph loaded
here, edited with :meth:`Graph.set` (the CLI's ``--set``, keys included) and run with
:func:`run` writes what ``gasfx run`` writes, bit for bit (the same ``density_hash``).

    import gasfx

    g = gasfx.load("graphs/jet.ron")
    g.set("drag.kd", 2.0)
    sim = gasfx.Simulation(g, scale=0.5)
    for _ in range(20):
        stats = sim.step()
    density = sim.field("density")          # float32, shape (nx, ny, nz)
    gasfx.run(g, frames=(1, 40), out="out/jet", progress=lambda f, last, s: print(f, last))

Errors in a graph raise :class:`GraphError` (with ``file``, ``line``, ``column``,
``node``, ``param`` and a ``hint``, as the CLI prints them); a failed simulation raises
:class:`SimulationError` (with the ``frame``); files that cannot be written raise
``OSError``.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple, Union

import numpy as np

from . import _gasfx

__version__: str = _gasfx.__version__

__all__ = [
    "Graph",
    "GraphError",
    "Simulation",
    "SimulationError",
    "load",
    "parse",
    "run",
    "ron",
]

PathLike = Union[str, "os.PathLike[str]"]


class GraphError(ValueError):
    """A graph that cannot be loaded, edited or compiled: what, where and how to fix it.

    Attributes: ``message`` (the CLI's whole message), ``file``, ``line`` and
    ``column`` (1-based, None where unknown), ``node`` and ``param`` (None where the
    error is not about one) and ``hint`` (how to fix it; may be empty).
    """

    def __init__(
        self,
        message: str,
        file: str = "",
        line: Optional[int] = None,
        column: Optional[int] = None,
        node: Optional[str] = None,
        param: Optional[str] = None,
        hint: str = "",
    ) -> None:
        super().__init__(message)
        self.message = message
        self.file = file
        self.line = line
        self.column = column
        self.node = node
        self.param = param
        self.hint = hint


class SimulationError(RuntimeError):
    """A simulation that failed (non-finite values, a sparse window out of memory, a
    checkpoint that cannot be used); ``frame`` is the frame it failed at, where known."""

    def __init__(self, message: str, frame: Optional[int] = None) -> None:
        super().__init__(message)
        self.message = message
        self.frame = frame


def ron(value: Any) -> str:
    """A Python value as RON text, as a graph file and ``--set`` write it.

    ``bool`` → ``true``/``false``; ``int``/``float`` → a number; ``str`` → a quoted
    string (a choice such as ``"exr"``); a ``tuple`` → ``(a, b, c)`` (vectors, and the
    ``(frame, value, "smooth")`` of a key); a ``list`` → ``[a, b]``; a ``dict`` →
    ``{"k": v}`` (e.g. ``{"keys": [(1, 20), (30, 80, "smooth")]}`` for a keyed curve).
    """
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, (float, np.floating)):
        v = float(value)
        if v != v or v in (float("inf"), float("-inf")):
            raise ValueError(f"{value}: graph values must be finite")
        return repr(v)
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, (tuple, np.ndarray)):
        return "(" + ", ".join(ron(v) for v in value) + ")"
    if isinstance(value, list):
        return "[" + ", ".join(ron(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{ron(str(k))}: {ron(v)}" for k, v in value.items()) + "}"
    raise TypeError(f"{value!r}: no RON form for a {type(value).__name__}")


class Graph:
    """A gasfx graph document: nodes, links and parameters (a RON graph file).

    Make one with :func:`load` or :func:`parse`; edit it with :meth:`set`; run it with
    :class:`Simulation` or :func:`run`. Graphs are values: :meth:`copy` before a wedge's
    edits to keep the original.
    """

    def __init__(self, native: "_gasfx.Graph") -> None:
        self._g = native

    @property
    def name(self) -> str:
        """The graph's name (the default output folder is ``out/<name>``)."""
        return self._g.name

    @property
    def file(self) -> str:
        """The file it was loaded from (or the name given to :func:`parse`)."""
        return self._g.file

    @property
    def frames(self) -> Tuple[int, int]:
        """The graph's frame range (first, last)."""
        return tuple(self._g.frames)  # type: ignore[return-value]

    @property
    def nodes(self) -> List[Tuple[str, str]]:
        """(id, kind) of every node, in file order."""
        return [tuple(n) for n in self._g.nodes()]  # type: ignore[misc]

    def set(self, key: str, value: Any) -> "Graph":
        """Sets parameter ``key`` ("node.param") to ``value``, as ``--set node.param=…``.

        ``value`` is a Python value (see :func:`ron`): a number, bool, a str for a
        choice or text, a tuple for a vector, or ``{"keys": [(frame, value, "smooth"),
        ...]}`` for a keyed curve (text that already is RON goes to :meth:`set_ron`). Raises :class:`GraphError` for an unknown node or
        parameter or a value out of its range. Returns the graph, so calls chain.
        """
        return self.set_ron(key, ron(value))

    def set_ron(self, key: str, text: str) -> "Graph":
        """Sets ``key`` to the RON text ``text`` (exactly the CLI's ``--set key=text``)."""
        self._g.set(f"{key}={text}")
        return self

    def check(self, scale: float = 1.0) -> str:
        """Compiles the graph; returns the schedule as ``gasfx check`` prints it.
        Raises :class:`GraphError`."""
        return self._g.check(scale)

    def to_ron(self) -> str:
        """The graph as graph-file text."""
        return self._g.to_ron()

    def save(self, path: PathLike) -> None:
        """Writes the graph file (atomically: a temporary file, then a rename)."""
        path = Path(path)
        tmp = path.with_name(f".{path.name}.tmp")
        tmp.write_text(self.to_ron())
        os.replace(tmp, path)

    def copy(self) -> "Graph":
        """An independent copy."""
        return parse(self.to_ron(), self.file)

    def __repr__(self) -> str:
        return f"<gasfx.Graph {self.name!r} from {self.file!r}, {len(self.nodes)} nodes>"


def load(path: PathLike) -> Graph:
    """Loads and validates a graph file. Raises :class:`GraphError` with file:line:column."""
    return Graph(_gasfx.Graph.load(os.fspath(path)))


def parse(text: str, file: str = "<string>") -> Graph:
    """A graph from RON text (``file`` names it in errors). Raises :class:`GraphError`."""
    return Graph(_gasfx.Graph.parse(text, file))


class Simulation:
    """A simulation of a graph, stepped frame by frame, its fields readable as arrays.

    ``scale`` multiplies the grid's resolution (a proxy), ``threads`` the worker threads
    (default: all cores; results are bit-identical for any count). The GIL is released
    while a frame is simulated.
    """

    def __init__(self, graph: Graph, scale: float = 1.0, threads: Optional[int] = None) -> None:
        self._s = _gasfx.Simulation(graph._g, scale, threads)
        self.graph = graph

    @property
    def frame(self) -> int:
        """Frames simulated so far (0 before the first :meth:`step`)."""
        return self._s.frame

    def step(self) -> Dict[str, Any]:
        """Simulates the next frame; returns its stats (the keys of stats.jsonl:
        ``frame``, ``particles``, ``smoke_total``, ``density_hash``, …)."""
        return json.loads(self._s.step())

    def stats(self) -> Optional[Dict[str, Any]]:
        """The last frame's stats (as :meth:`step` returned them), None before the first."""
        s = self._s.stats()
        return None if s is None else json.loads(s)

    @property
    def fields(self) -> List[str]:
        """The names :meth:`field` takes for this simulation."""
        return self._s.fields()

    def field(self, name: str) -> np.ndarray:
        """Field ``name`` of the current frame as float32, indexed ``[i, j, k]`` (x, y, z).

        ``"density"`` and the channels present (``"temperature"`` in kelvin above
        ambient, ``"fuel"``, ``"flame"``, ``"soot"``) are the merged fields the outputs
        draw (grid plus fast particles); ``"grid.smoke"``, ``"grid.temperature"``, … the
        grid's own; ``"velocity"`` is cell-centred, shape (nx, ny, nz, 3), m/s;
        ``"solid"`` is 1 in solid cells. The array is the simulation's values copied once
        out of its state (which the next step overwrites in place) and viewed, not copied
        again, in Fortran order: ``a[i, j, k]`` is cell (i, j, k).
        """
        flat, shape = self._s.field(name)
        if len(shape) == 4:
            # component planes, each x fastest: [a, k, j, i] in C order, viewed as [i, j, k, a]
            return flat.reshape((3, shape[2], shape[1], shape[0])).transpose(3, 2, 1, 0)
        return flat.reshape(tuple(shape), order="F")

    @property
    def grid(self) -> Dict[str, Any]:
        """What the fields cover: ``dims`` (nx, ny, nz), ``dx`` (m) and ``origin`` (the
        world position of cell (0, 0, 0)'s min corner; a sparse simulation's window)."""
        dims, dx, origin = self._s.grid()
        return {"dims": tuple(dims), "dx": dx, "origin": tuple(origin)}

    def write_outputs(self, out: PathLike) -> None:
        """Writes the graph's image and volume outputs of the current frame under ``out``
        (``frames/``, ``volumes/``), as ``gasfx run`` would."""
        self._s.write_outputs(os.fspath(out))

    def checkpoint(self, out: PathLike) -> Path:
        """Writes the full state under ``out/cache/``; returns the file."""
        return Path(self._s.checkpoint(os.fspath(out)))

    def restore(self, path: PathLike) -> int:
        """Continues from a checkpoint file (of this graph and scale); returns its frame.
        Raises :class:`SimulationError` for one of another graph or a damaged one."""
        return self._s.restore(os.fspath(path))

    def __repr__(self) -> str:
        return f"<gasfx.Simulation of {self.graph.name!r} at frame {self.frame}>"


Progress = Callable[[int, int, Optional[Dict[str, Any]]], Optional[bool]]


def run(
    graph: Graph,
    frames: Optional[Sequence[int]] = None,
    out: Optional[PathLike] = None,
    progress: Optional[Progress] = None,
    resume: bool = False,
    scale: float = 1.0,
    threads: Optional[int] = None,
    checkpoints: bool = True,
    render: bool = True,
) -> List[Dict[str, Any]]:
    """Runs frames ``frames`` = (first, last) (default: the graph's) into ``out``
    (default ``out/<graph name>``) as ``gasfx run`` does: images, volumes, flipbooks,
    stats.jsonl and checkpoints (``checkpoints=False``: none), continuing from the newest
    checkpoint with ``resume=True``.

    ``progress(frame, last, stats)`` is called after every frame (``stats`` None for
    frames before ``first``, which are simulated but not written); returning ``False``
    stops the job after that frame, and an exception it raises stops the job and is
    raised here. Returns the stats of the frames written.
    """
    first, last = graph.frames if frames is None else (int(frames[0]), int(frames[1]))
    out = Path("out") / graph.name if out is None else Path(out)
    cb = None
    if progress is not None:

        def cb(frame: int, last_frame: int, record: Optional[str]) -> Optional[bool]:
            return progress(frame, last_frame, None if record is None else json.loads(record))

    records = _gasfx.run(
        graph._g, first, last, os.fspath(out), cb, resume, scale, threads, checkpoints, render
    )
    return [json.loads(r) for r in records]
