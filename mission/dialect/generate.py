"""Regenerate ``concord.py`` from ``concord.xml`` with pymavlink's mavgen.

    .venv/bin/python -m mission.dialect.generate

``concord.xml`` includes common.xml, which is taken from the installed pymavlink (with
the files it includes) so that the generated module matches the common messages the
rest of pymavlink speaks. A test checks that the committed module is what this makes.
"""

from __future__ import annotations

import shutil
import sys
import tempfile
from pathlib import Path

import pymavlink
from pymavlink.generator import mavgen

HERE = Path(__file__).resolve().parent
XML = HERE / "concord.xml"
MODULE = HERE / "concord.py"
COMMON = Path(pymavlink.__file__).parent / "dialects" / "v20"
INCLUDED = ("common.xml", "standard.xml", "minimal.xml")


def generate(output: Path) -> None:
    """Write the Python 3, MAVLink 2 module of the Concord dialect to ``output``."""
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        shutil.copy(XML, work / XML.name)
        for name in INCLUDED:
            shutil.copy(COMMON / name, work / name)
        opts = mavgen.Opts(
            output=str(work / "concord"), wire_protocol="2.0", language="Python3", validate=True
        )
        if not mavgen.mavgen(opts, [str(work / XML.name)]):
            raise RuntimeError("mavgen failed on concord.xml")
        text = (work / "concord.py").read_text().replace(str(work) + "/", "")
        output.write_text(text)


if __name__ == "__main__":
    generate(Path(sys.argv[1]) if len(sys.argv) > 1 else MODULE)
    print(f"wrote {sys.argv[1] if len(sys.argv) > 1 else MODULE}")
