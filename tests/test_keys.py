"""Key files (mission.wire.keys) and the world's authenticated datagrams (DatagramGuard, WorldCodec)."""

import os
import stat
import time

import pytest

from mission.dialect import concord as M
from mission.dialect.signing import DatagramGuard
from mission.dialect.world import (
    GROUND_STATION,
    ROVER,
    WORLD_COMPONENT_ID,
    WORLD_SYSTEM_ID,
    Flow,
    Grant,
    Join,
    Reached,
    WorldCodec,
)
from mission.wire.keys import KeyFileError, KeyFolder, fresh_key, read_key, write_key
from tests.intruders import WRONG_KEY, codec

KEY = bytes(range(100, 132))


def test_a_key_file_readable_by_others_is_refused_with_the_chmod_that_fixes_it(tmp_path):
    path = tmp_path / "key"
    path.write_text(KEY.hex() + "\n")
    for mode in (0o644, 0o640, 0o604):
        path.chmod(mode)
        with pytest.raises(KeyFileError, match=f"permissions 0{mode:o} .* too open.*chmod 600 {path}"):
            read_key(path)
    path.chmod(0o600)
    assert read_key(path) == KEY
    path.chmod(0o400)
    assert read_key(path) == KEY


@pytest.mark.parametrize("text, says", [
    ("42" * 31, "64 hex digits"), ("42" * 33, "64 hex digits"), ("zz" * 32, "64 hex digits"), ("", "64 hex digits"),
])
def test_a_key_of_the_wrong_length_or_form_is_one_line(tmp_path, text, says):
    path = tmp_path / "key"
    path.write_text(text)
    path.chmod(0o600)
    with pytest.raises(KeyFileError, match=says):
        read_key(path)


def test_a_missing_key_or_a_folder_is_one_line(tmp_path):
    with pytest.raises(KeyFileError, match="cannot read"):
        read_key(tmp_path / "none")
    (tmp_path / "dir").mkdir(mode=0o700)
    with pytest.raises(KeyFileError):
        read_key(tmp_path / "dir")


def test_a_key_folder_is_private_and_goes_when_removed(tmp_path):
    folder = KeyFolder(signing=fresh_key(), world=fresh_key())
    signing, world = folder.file("signing.key"), folder.file("world.key")
    assert stat.S_IMODE(os.stat(folder.path).st_mode) == 0o700
    for path, key in ((signing, folder.signing), (world, folder.world)):
        assert stat.S_IMODE(os.stat(path).st_mode) == 0o600 and read_key(path) == key
    assert KeyFolder(world=fresh_key()).file("signing.key") is None
    path = folder.path
    folder.remove()
    assert not path.exists()
    folder.remove()
    write_key(tmp_path / "k", KEY)
    with pytest.raises(FileExistsError):  # never over a file that is there
        write_key(tmp_path / "k", KEY)


def _signed(sysid: int, component: int, key: bytes, *messages, stamp: int | None = None) -> bytes:
    mav = codec(sysid, component, key)
    if stamp is not None:
        mav.signing.timestamp = stamp
    return b"".join(m.pack(mav) for m in messages)


def test_the_guard_takes_only_whole_datagrams_of_fresh_frames_signed_with_its_key():
    guard = DatagramGuard(KEY, 1000)
    now = time.time()
    hb = M.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3)
    good = _signed(1, 1, KEY, hb, hb)
    assert len(guard.frames(good, now)) == 2
    assert guard.frames(good, now) == "replayed"  # the same datagram again
    assert guard.frames(_signed(1, 1, WRONG_KEY, hb), now) == "bad signature"
    assert guard.frames(hb.pack(M.MAVLink(None, 1, 1)), now) == "unsigned"
    assert guard.frames(b"\x00" * 40, now) == "not a signed frame"
    assert guard.frames(_signed(5, 1, KEY, hb)[:-3], now) == "truncated"
    assert guard.frames(b"\xfd" * 1001, now) == "oversize"
    assert guard.frames(b"", now) == "empty"
    fresh = _signed(2, 1, KEY, hb)
    mixed = fresh + _signed(3, 1, WRONG_KEY, hb)
    assert guard.frames(mixed, now) == "bad signature"
    assert guard.frames(fresh, now) != "replayed"  # the refused datagram changed no stream
    stale = _signed(4, 1, KEY, hb, stamp=int((now - 1420070400 - 120) * 1e5))
    assert guard.frames(stale, now) == "replayed"  # a new stream two minutes behind the clock


def test_a_participant_speaks_only_for_itself_and_only_the_world_grants():
    world = WorldCodec(WORLD_SYSTEM_ID, WORLD_COMPONENT_ID, key=KEY)
    vehicle = WorldCodec(2, key=KEY)
    station = WorldCodec(255, 190, key=KEY)
    assert world.parse(vehicle.pack(Reached(2, 0)), ("127.0.0.1", 5)) == [Reached(2, 0)]
    assert world.parse(vehicle.pack(Reached(3, 0)), ("127.0.0.1", 5)) == []  # vehicle 2 speaking for 3
    assert world.parse(station.pack(Flow(255, 1, 9)), ("127.0.0.1", 6)) == [Flow(255, 1, 9)]
    assert [g.until_us for g in vehicle.parse(world.pack(Grant(2, 0, 20_000)))] == [20_000]
    assert vehicle.parse(station.pack(Grant(2, 0, 10**9))) == []  # a grant not from the world
    assert world.refused == {"speaks for another sender": 1} and world.refused_from == {"127.0.0.1:5": 1}
    assert vehicle.refused == {"speaks for another sender": 1}


def test_forgeries_without_the_key_are_refused_by_reason_and_source():
    world = WorldCodec(WORLD_SYSTEM_ID, WORLD_COMPONENT_ID, key=KEY)
    forger = WorldCodec(200, key=WRONG_KEY)
    source = ("127.0.0.1", 40000)
    assert world.parse(forger.pack(Join(200, ROVER)), source) == []
    unsigned = Join(255, GROUND_STATION).message().pack(M.MAVLink(None, 255, 190))
    assert world.parse(unsigned, source) == []
    assert world.refused == {"bad signature": 1, "unsigned": 1} and world.refused_from == {"127.0.0.1:40000": 2}
