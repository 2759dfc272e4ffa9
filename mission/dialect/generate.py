"""Regenerate ``concord.py`` from ``concord.xml`` with pymavlink's mavgen.

    .venv/bin/python -m mission.dialect.generate

``concord.xml`` includes common.xml; it and the files it includes are kept in
``mavlink/``, as they were in :data:`MAVLINK_XML_FROM`, so that the module is made from
files in this repository and a new pymavlink release changes nothing of ours. Tests
check that the committed module holds every message and enum of these files
(``tests/test_dialect.py``), and that its common messages agree with the installed
pymavlink's (so that Concord's frames stay readable by pymavlink tools). To take a newer
common.xml, copy the three files from that pymavlink's ``dialects/v20`` and run this.
"""

from __future__ import annotations

import shutil
import sys
import tempfile
from pathlib import Path

from pymavlink.generator import mavgen

HERE = Path(__file__).resolve().parent
XML = HERE / "concord.xml"
MODULE = HERE / "concord.py"
COMMON = HERE / "mavlink"
INCLUDED = ("common.xml", "standard.xml", "minimal.xml")  #: in COMMON
MAVLINK_XML_FROM = "pymavlink 2.4.50"  #: where COMMON's files were copied from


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
