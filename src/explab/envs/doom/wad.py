"""MyWayHome's WAD and its variants: where episodes start, and the sparse variants made by
patching the map variables (``MINI``) and the ENTER script's angle in the compiled ACS
(``BEHAVIOR``) of the WAD that the ``vizdoom`` package bundles, checked byte for byte against
the original first and cached atomically (:func:`variant_wad`)."""

from __future__ import annotations

import hashlib
import os
import struct
from dataclasses import dataclass
from pathlib import Path

from explab.envs.doom.engine import INSTALL, require_vizdoom
from explab.errors import ConfigError

WAD_NAME = "my_way_home.wad"
GOAL = (1040.0, -352.0)  # the GreenArmor (TID 22)
# The script's MapSpot TIDs 10..26. TID 22 is the armour's too, yet GetActorX(22) finds the
# MapSpot at (694, 58): no dense start lands on the goal (150 seeded resets hit all 17 spots).
FIRST_SPOT, NUM_SPOTS = 10, 17
# ACS angles are fixed point turns: 0.0 east, 0.25 north, 0.5 west.
EAST, WEST = 0x0000, 0x8000


@dataclass(frozen=True)
class Variant:
    """Where episodes start: one MapSpot TID and a fixed ACS angle, or the map's own draw."""

    spot: int | None = None
    angle: int | None = None


VARIANTS: dict[str, Variant] = {
    "MyWayHome-Dense": Variant(),
    "MyWayHome-Sparse": Variant(spot=10, angle=EAST),  # (240, -176), a long way from the goal
    "MyWayHome-VerySparse": Variant(spot=15, angle=WEST),  # (544, -672), the farthest room
}


# ---------------------------------------------------------------------------------- the WAD


class WadError(ConfigError):
    """The bundled WAD is not the one the variants were made from."""


def source_wad() -> Path:
    return Path(require_vizdoom().scenarios_path) / WAD_NAME


def read_lumps(data: bytes) -> dict[str, tuple[int, int]]:
    """Lump name -> (offset, size) of a WAD's directory."""
    if len(data) < 12 or data[:4] not in (b"PWAD", b"IWAD"):
        raise WadError("not a WAD file (no PWAD/IWAD header)")
    count, table = struct.unpack_from("<ii", data, 4)
    lumps = {}
    for i in range(count):
        offset, size, name = struct.unpack_from("<ii8s", data, table + 16 * i)
        lumps[name.rstrip(b"\0").decode("ascii")] = (offset, size)
    return lumps


def _pcode(code: bytes, pc: int) -> tuple[int, int]:
    """(p-code, next pc) in ACSe's compact form: codes from 240 take a second byte."""
    op = code[pc]
    if op >= 240:
        return 240 + ((op - 240) << 8) + code[pc + 1], pc + 2
    return op, pc + 1


# The compact ACS of MyWayHome's ENTER script (script 2), as (p-code, operand bytes):
# target_id = random(map_point_start_id, map_point_start_id + map_points - 1)
# SetActorPosition(0, GetActorX(target_id), GetActorY(target_id), 0.0, 0)
# SetActorAngle(0, random(0.0, 1.0)); reward = 0; ClearInventory();
PUSHNUMBER, ADD, SUBTRACT, ASSIGNSCRIPTVAR, PUSHSCRIPTVAR, PUSHMAPVAR = 3, 14, 15, 25, 28, 29
DROP, RANDOM, CLEARINVENTORY, PUSHBYTE, PUSH2BYTES, ASSIGNGLOBALVAR = 54, 57, 142, 167, 176, 181
GETACTORX, GETACTORY, DUP, SETACTORANGLE, SETACTORPOSITION, TERMINATE = 196, 197, 216, 276, 283, 1
ENTER_SCRIPT: tuple[tuple[int, bytes], ...] = (
    (PUSHMAPVAR, b"\x02"), (PUSHMAPVAR, b"\x02"), (PUSHMAPVAR, b"\x03"), (ADD, b""),
    (PUSHBYTE, b"\x01"), (SUBTRACT, b""), (RANDOM, b""), (ASSIGNSCRIPTVAR, b"\x00"),
    (PUSHBYTE, b"\x00"), (PUSHSCRIPTVAR, b"\x00"), (GETACTORX, b""),
    (PUSHSCRIPTVAR, b"\x00"), (GETACTORY, b""), (PUSH2BYTES, b"\x00\x00"),
    (SETACTORPOSITION, b""), (DROP, b""),
    (PUSH2BYTES, b"\x00\x00"), (PUSHNUMBER, struct.pack("<i", 0x10000)),  # 0 (the player), 0.0; 1.0
    (RANDOM, b""), (SETACTORANGLE, b""),
    (PUSHBYTE, b"\x00"), (ASSIGNGLOBALVAR, b"\x00"), (CLEARINVENTORY, b""), (TERMINATE, b""),
)
OPERAND_BYTES = {PUSHNUMBER: 4, PUSHBYTE: 1, PUSH2BYTES: 2, PUSHMAPVAR: 1, PUSHSCRIPTVAR: 1,
                 ASSIGNSCRIPTVAR: 1, ASSIGNGLOBALVAR: 1}
KNOWN_PCODES = frozenset(op for op, _ in ENTER_SCRIPT) | {DUP}  # DUP: in the patched script
ANGLE_AT = 16  # ENTER_SCRIPT index of the PUSH2BYTES that opens SetActorAngle's arguments
MAP_VARS = (0x05200000, 22, FIRST_SPOT, NUM_SPOTS)  # armour_x = 1312.0, armour_tid, spots


def disassemble(code: bytes, pc: int, count: int) -> list[tuple[int, int, bytes]]:
    """``count`` instructions from ``pc`` as (address, p-code, operand bytes), for the
    p-codes of :data:`ENTER_SCRIPT` (anything else has unknown operands and stops here)."""
    out = []
    for _ in range(count):
        start = pc
        op, pc = _pcode(code, pc)
        if op not in KNOWN_PCODES:
            raise WadError(f"unexpected ACS p-code {op} at {start}")
        n = OPERAND_BYTES.get(op, 0)
        out.append((start, op, code[pc:pc + n]))
        pc += n
    return out


def _chunks(behavior: bytes) -> dict[bytes, tuple[int, int]]:
    """Chunk id -> (payload offset, size) of a compact enhanced (ACSe) BEHAVIOR lump. Its
    header's directory offset points at an old-format stub directory, preceded by the
    format's marker and, before that, the real chunks' offset."""
    if behavior[:4] != b"ACS\0":
        raise WadError("BEHAVIOR is not compiled ACS")
    (directory,) = struct.unpack_from("<I", behavior, 4)
    if behavior[directory - 4:directory] != b"ACSe":
        raise WadError("BEHAVIOR is not in ZDoom's compact enhanced ACS format (ACSe)")
    (pos,) = struct.unpack_from("<I", behavior, directory - 8)
    end = directory - 8
    chunks = {}
    while pos + 8 <= end:
        name, size = behavior[pos:pos + 4], struct.unpack_from("<I", behavior, pos + 4)[0]
        chunks[name] = (pos + 8, size)
        pos += 8 + size
    return chunks


@dataclass(frozen=True)
class Patch:
    """Where, in the BEHAVIOR lump, a variant's bytes go."""

    spots_at: int  # map_point_start_id and map_points, 8 bytes in MINI
    angle_at: int  # the 8 bytes pushing SetActorAngle's tid and random()'s two bounds


def locate(behavior: bytes) -> Patch:
    """Find the map variables and the ENTER script's angle, checking every byte around them
    against the bundled MyWayHome, so that another WAD is refused rather than mis-patched."""
    chunks = _chunks(behavior)
    if b"MINI" not in chunks or b"SPTR" not in chunks:
        raise WadError("BEHAVIOR has no MINI (map variable values) or SPTR (scripts) chunk")
    at, size = chunks[b"MINI"]
    values = struct.unpack_from(f"<{size // 4}i", behavior, at)
    if values[0] != 0 or tuple(values[1:5]) != MAP_VARS:
        raise WadError(f"the map variables are {values}, not MyWayHome's (0, {MAP_VARS})")
    at_sptr, size = chunks[b"SPTR"]
    scripts = {}
    for i in range(size // 8):
        number, kind, _argc, address = struct.unpack_from("<hBBI", behavior, at_sptr + 8 * i)
        scripts[number] = (kind, address)
    if scripts.get(2, (None,))[0] != 4:
        raise WadError("script 2 is not an ENTER script")
    try:
        code = disassemble(behavior, scripts[2][1], len(ENTER_SCRIPT))
    except (WadError, IndexError) as err:
        raise WadError(f"the ENTER script is not MyWayHome's random MapSpot and angle ({err})") from None
    if tuple((op, arg) for _, op, arg in code) != ENTER_SCRIPT:
        raise WadError("the ENTER script is not MyWayHome's random MapSpot and angle")
    return Patch(spots_at=at + 12, angle_at=code[ANGLE_AT][0])


def patch_behavior(behavior: bytes, variant: Variant) -> bytes:
    """MINI's map_point_start_id/map_points set to ``spot``/1, and ``random(0.0, 1.0)`` to
    ``random(angle, angle)``. The original pushes its 0 (the player's tid) and 0.0 as two
    bytes and 1.0 as a number (8 bytes); a half turn fits in no byte, so the same 8 bytes
    become: push byte 0, push number ``angle``, DUP. Lengths, addresses and the one random()
    draw (which keeps the game's RNG stream as it was) stay as they were."""
    if variant.spot is None:
        return behavior
    where = locate(behavior)
    out = bytearray(behavior)
    struct.pack_into("<ii", out, where.spots_at, variant.spot, 1)
    out[where.angle_at:where.angle_at + 8] = (
        bytes([PUSHBYTE, 0, PUSHNUMBER]) + struct.pack("<i", variant.angle) + bytes([DUP])
    )
    return bytes(out)


def patch_wad(data: bytes, variant: Variant) -> bytes:
    offset, size = read_lumps(data)["BEHAVIOR"]
    patched = patch_behavior(data[offset:offset + size], variant)
    return data[:offset] + patched + data[offset + size:]


def cache_dir() -> Path:
    """``$XDG_CACHE_HOME/explab/vizdoom`` (``~/.cache/...``), or the temporary directory's
    where that cannot be made (a read-only home)."""
    root = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    path = Path(root) / "explab" / "vizdoom"
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError:
        import tempfile

        path = Path(tempfile.gettempdir()) / "explab-vizdoom"
        path.mkdir(parents=True, exist_ok=True)
    return path


def variant_wad(name: str) -> Path:
    """The WAD of one variant: the bundled file for Dense, else a patched copy cached under
    a name holding the source's hash. It is written atomically (a temporary file, then a
    rename), so workers that make it at once cannot read half a file."""
    from explab.core.atomic import atomic_write

    src = source_wad()
    data = src.read_bytes()
    try:  # refuse an unexpected WAD, for every variant: the probe reads its map too
        offset, size = read_lumps(data)["BEHAVIOR"]
        locate(data[offset:offset + size])
    except (WadError, KeyError, struct.error) as err:
        raise WadError(
            f"'{src}' is not the MyWayHome WAD that the vizdoom: variants are made from "
            f"({err}). Reinstall vizdoom as explab pins it: `{INSTALL}`"
        ) from None
    variant = VARIANTS[name]
    if variant.spot is None:
        return src
    digest = hashlib.sha256(data).hexdigest()[:16]
    path = cache_dir() / f"my_way_home-{name}-{digest}.wad"
    if not path.is_file():
        patched = patch_wad(data, variant)

        def write(tmp: str) -> None:
            Path(tmp).write_bytes(patched)

        atomic_write(path, write)
    return path
