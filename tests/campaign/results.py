"""A campaign's results: rows of what was measured against what it must be, printed as a table."""

from __future__ import annotations

import sys
from dataclasses import dataclass, field
from typing import TextIO


@dataclass
class Row:
    """One measured quantity: what, its value, what it must be, and whether it is."""

    check: str
    value: str
    must: str
    ok: bool


@dataclass
class Results:
    """The rows of one campaign, in the order they were measured."""

    title: str
    rows: list[Row] = field(default_factory=list)

    def add(self, check: str, value: object, must: str = "", ok: bool = True) -> bool:
        """Record a row (``must`` empty: a number reported, not checked); whether it held."""
        self.rows.append(Row(check, str(value), must, bool(ok)))
        return bool(ok)

    @property
    def failed(self) -> list[Row]:
        """The rows that did not hold."""
        return [r for r in self.rows if not r.ok]

    def print(self, stream: TextIO | None = None) -> None:
        """The table, one row a line, FAIL marking the rows that did not hold."""
        out = sys.stdout if stream is None else stream
        widths = [max([len(h)] + [len(getattr(r, a)) for r in self.rows])
                  for h, a in (("check", "check"), ("value", "value"), ("must be", "must"))]
        print(f"\n{self.title}", file=out)
        line = "  ".join(h.ljust(w) for h, w in zip(("check", "value", "must be"), widths))
        print(line + "  result", file=out)
        print("-" * (len(line) + 8), file=out)
        for r in self.rows:
            cells = (r.check, r.value, r.must)
            print("  ".join(c.ljust(w) for c, w in zip(cells, widths)) + ("  ok" if r.ok else "  FAIL"), file=out)
        verdict = "all held" if not self.failed else f"{len(self.failed)} FAILED"
        print(f"{len(self.rows)} rows, {verdict}", file=out, flush=True)
