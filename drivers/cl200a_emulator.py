"""A CL-200A emulator: the device side of the protocol, served on a pty.

The light comes from an injected callable, sampled at each trigger: ``xyz() ->
(X, Y, Z)`` in lx (Y is the illuminance) for a meter with one head, or
``head_xyz(head) -> (X, Y, Z)`` for one with several receptor heads (``heads``, head
numbers 0..29), called once per head in EXT mode at the trigger, so every head's
values are of one integration. The emulator is as strict as the meter
(docs/protocols.md section 1):

- it hears only 9600 baud (a client at another speed gets nothing), and only
  well-formed frames: ``STX`` + 8-char body + ``ETX`` + BCC + ``CR LF`` with the
  right BCC, to a fitted head or ``99`` (all heads). Anything else gets no reply:
  a head that is not fitted cannot answer;
- before PC mode (command 54) it answers nothing but 54;
- EXT mode (40 to a head) before hold (55) answers error 4; a reading before
  EXT mode, or before a trigger since it, answers error 4 ("set hold again,
  then EXT"). Entering PC mode again leaves hold and EXT mode on every head;
- in its default, timed mode every request takes the wire time of 9600 baud
  7E1 (10 bits a byte: 14.6 ms for a request) before the meter answers, and
  the reply comes byte by byte at that pace (33 ms for 32 bytes). ``fast=True``
  drops the waits (the virtual lab's fast mode); everything else is the same.

Choices the public facts leave open, made here (docs/drivers.md): the reply
to command 54 is the plain body ``NN54    `` (head, command, four spaces: what
a public client's disabled check expects), answered by any fitted head, so an
emulated meter cannot be told from a real one by its bytes, and whoever serves it
declares its identity (:data:`IDENTITY`); hold (55) to ``99`` holds every head, to
one fitted head that head, without a reply either way; the EXT-mode reply is
``NN40`` + status ``1``, the error char, ``1``, ``0``; readings use the status
chars ``1``/``1`` as in the verified example. Commands 01 (X, Y, Z), 02 (Ev, x, y),
03 (Ev, u', v'), 08 (Ev, correlated colour temperature in K, delta-uv by Ohno 2013,
error 7 outside 1000-100 000 K or beyond |delta-uv| 0.05) and 15 (Ev, dominant
wavelength in nm, negative for a complementary one, and excitation purity in
%, against the equal-energy white x = y = 1/3, to 1 nm) are answered. The
meter's range is 0.1 lx (below: code 6, low luminance) to 99 990 lx (above:
code 5, values zero). Another command gets code 3. Commands to all heads
(``99...``) get no reply.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from functools import cache

import numpy as np

from drivers.cl200a import (
    ALL_HEADS,
    CRLF,
    EMULATED_IDENTITY,
    EMULATOR_STATUS,
    ETX,
    HEAD_NUMBERS,
    SETTINGS,
    STX,
    bcc,
    check_heads,
    encode_value,
    frame,
)
from drivers.errors import ConfigError
from drivers.faults import FaultPlan
from drivers.pty_server import PtyServer, Reply, byte_time_s, paced, take_through

log = logging.getLogger(__name__)
COMMAND_NAMES = {"54": "pc-mode", "55": "hold", "01": "xyz", "02": "evxy", "03": "evuv",
                 "08": "evtcp", "15": "evdw"}
"""Fault-plan names of the commands (40 is ``ext`` to head 00, ``trigger`` to 99)."""
COMMANDS = ("pc-mode", "hold", "ext", "trigger", "xyz", "evxy", "evuv", "evtcp", "evdw")
FAULTS = ("no-reply", "bad-bcc", "truncated", "extra-bytes", "error", "nak", "disconnect")
READINGS = ("xyz", "evxy", "evuv", "evtcp", "evdw")
MIN_LX, MAX_LX = 0.1, 99990.0
CCT_RANGE_K, MAX_DUV = (1000.0, 100000.0), 0.05
EQUAL_ENERGY_xy = (1 / 3, 1 / 3)
BAUDRATE = SETTINGS["baudrate"]
BYTE_S = byte_time_s(BAUDRATE, 10)
"""One byte at 9600 baud 7E1: start, 7 data, parity, stop = 10 bits."""
FRAME_LENGTH = 14
EXTRA = b"\x00\x7f"
PC_MODE_REPLY = b"0054    "
IDENTITY = EMULATED_IDENTITY
"""The identity to declare for this emulator: CL200A(..., identity=IDENTITY)."""
OK, EXT_ERROR, UNKNOWN = b" ", b"4", b"3"
ALL = b"%02d" % ALL_HEADS
XYZ = tuple[float, float, float]


def command_name(body: bytes) -> str:
    code = body[2:4].decode("ascii", errors="replace")
    if code == "40":
        return "trigger" if body[:2] == ALL else "ext"
    return COMMAND_NAMES.get(code, code)


def request_body(request: bytes, heads: tuple[int, ...] = (0,)) -> tuple[bytes | None, str]:
    """The body of a request frame, or None and why a meter with ``heads`` fitted would
    not hear it (a head that is not fitted cannot answer).

    >>> request_body(frame(b"00541   "))
    (b'00541   ', 'ok')
    >>> request_body(b"\\x0200541   \\x0319\\r\\n")
    (None, 'bad BCC 19, expected 13')
    >>> request_body(frame(b"07011200"), heads=(0, 1))
    (None, 'head 07 is not fitted (fitted: 00, 01)')
    """
    if len(request) != FRAME_LENGTH or request[:1] != STX or request[9:10] != ETX:
        return None, f"not a {FRAME_LENGTH}-byte STX body ETX BCC CR LF frame"
    body, check = request[1:9], request[10:12]
    if check != bcc(body):
        return None, f"bad BCC {check.decode('latin-1')}, expected {bcc(body).decode()}"
    head = body[:2].decode("latin-1")
    if head != ALL.decode() and not (head.isdigit() and int(head) in HEAD_NUMBERS):
        return None, (f"head {head!r}: not a head number (00..{HEAD_NUMBERS.stop - 1}, "
                      f"{ALL_HEADS})")
    if head != ALL.decode() and int(head) not in heads:
        fitted = ", ".join(f"{h:02d}" for h in heads)
        return None, f"head {head} is not fitted (fitted: {fitted})"
    return body, "ok"


@cache
def _colour():
    """colour-science and the CIE 1931 CMFs, imported on first use (commands 08, 15)."""
    import colour

    return colour, colour.MSDS_CMFS["CIE 1931 2 Degree Standard Observer"]


def XYZ_to_Ev_TCP_duv(X: float, Y: float, Z: float) -> tuple[float, float, float] | None:
    """Ev, correlated colour temperature (K) and delta-uv (Ohno 2013), or None when
    the light is black or outside the emulated meter's range (its error 7).

    >>> Ev, T, duv = XYZ_to_Ev_TCP_duv(109.85, 100.0, 35.58)  # CIE illuminant A
    >>> round(T), abs(duv) < 1e-4
    (2855, True)
    """
    colour, _ = _colour()
    if X + Y + Z <= 0:
        return None
    uv = colour.xy_to_UCS_uv(colour.XYZ_to_xy(np.array([X, Y, Z])))
    T, duv = (float(v) for v in colour.uv_to_CCT(uv, method="Ohno 2013"))
    if not (CCT_RANGE_K[0] <= T <= CCT_RANGE_K[1] and abs(duv) <= MAX_DUV):
        return None
    return Y, T, duv


def XYZ_to_Ev_dominant_purity(X: float, Y: float, Z: float) -> tuple[float, float, float]:
    """Ev, dominant wavelength (nm; negative: complementary) and excitation purity (%)
    against the equal-energy white.

    >>> Ev, wl, purity = XYZ_to_Ev_dominant_purity(109.85, 100.0, 35.58)
    >>> wl, round(purity)
    (583.0, 57)
    """
    colour, cmfs = _colour()
    if X + Y + Z <= 0:
        return Y, 0.0, 0.0
    xy, white = colour.XYZ_to_xy(np.array([X, Y, Z])), np.array(EQUAL_ENERGY_xy)
    if np.allclose(xy, white, atol=1e-6):
        return Y, 0.0, 0.0
    wavelength = float(colour.dominant_wavelength(xy, white, cmfs)[0])
    purity = float(colour.excitation_purity(xy, white, cmfs))
    return Y, wavelength, 100.0 * purity


class CL200AEmulator:
    """Answers CL-200A requests from the light that ``xyz`` (one head) or ``head_xyz``
    (any heads: called with the head number) reports; give exactly one of them.

    ``heads``: the receptor heads fitted (head numbers 0..29, default head 00 alone); a
    request for another head is not heard. ``fast=True`` answers at once instead of
    taking the wire time (the virtual lab). ``refused`` lists (request, reason) for every
    request the meter did not hear. ``held``, ``ext``: the heads in hold and EXT mode.
    """

    def __init__(self, xyz: Callable[[], XYZ] | None = None,
                 faults: FaultPlan | None = None, *, fast: bool = False,
                 heads: tuple[int, ...] = (0,),
                 head_xyz: Callable[[int], XYZ] | None = None) -> None:
        self.heads = check_heads(heads, "CL-200A emulator")
        if (xyz is None) == (head_xyz is None):
            raise ConfigError("CL-200A emulator: give exactly one of xyz() (one head) or "
                              "head_xyz(head) (any heads)")
        if xyz is not None and len(self.heads) > 1:
            raise ConfigError(f"CL-200A emulator: heads={self.heads}: several heads see "
                              "different light; give head_xyz(head) instead of xyz()")
        self.xyz = xyz
        self.head_xyz: Callable[[int], XYZ] = head_xyz or (lambda head: xyz())
        self.faults = faults or FaultPlan()
        self.fast = fast
        self.pc_mode = False
        self.held: set[int] = set()
        self.ext: set[int] = set()
        self._measured: dict[int, XYZ] = {}
        self.received: list[bytes] = []
        self.refused: list[tuple[bytes, str]] = []

    @staticmethod
    def parse_faults(spec: str | None) -> FaultPlan:
        return FaultPlan.parse(spec, FAULTS, COMMANDS)

    def split_request(self, buffer: bytearray) -> bytes | None:
        return take_through(buffer, CRLF)

    def _refuse(self, request: bytes, reason: str) -> Reply:
        self.refused.append((request, reason))
        log.debug("CL-200A emulator: no reply to %r: %s", request, reason)
        return Reply()

    def handle(self, request: bytes) -> Reply:
        self.received.append(request)
        body, why = request_body(request, self.heads)
        fault = self.faults.on_command(command_name(body) if body else "?")
        if fault and fault.kind == "disconnect":
            return Reply(disconnect=True)
        if body is None:
            return self._refuse(request, why)
        if not self.pc_mode and command_name(body) != "pc-mode":
            return self._refuse(request, "not in PC mode: send command 54 first")
        reply = self._answer(body, fault.value if fault and fault.kind == "error" else None,
                             nak=bool(fault and fault.kind == "nak"))
        if reply is None or (fault and fault.kind == "no-reply"):
            return Reply()
        if fault and fault.kind == "bad-bcc":
            wrong = b"%02X" % (int(reply[-4:-2], 16) ^ 0x5A)
            reply = reply[:-4] + wrong + CRLF
        elif fault and fault.kind == "truncated":
            reply = reply[: len(reply) // 2]
        elif fault and fault.kind == "extra-bytes":
            reply = reply + EXTRA
        if self.fast:
            return Reply.now(reply)
        return Reply(tuple(paced(reply, BYTE_S, start_s=len(request) * BYTE_S)))

    def _answer(self, body: bytes, error: int | None, nak: bool) -> bytes | None:
        name = command_name(body)
        head = int(body[:2])
        to_all = head == ALL_HEADS
        if name == "pc-mode":
            self.pc_mode = True
            self.held.clear()
            self.ext.clear()
            self._measured.clear()
            return None if to_all else frame(body[:2] + PC_MODE_REPLY[2:])
        if name == "hold":
            for held in (self.heads if to_all else (head,)):
                self.held.add(held)
                self.ext.discard(held)
            return None
        if name == "trigger":  # one integration: every head in EXT mode sampled now
            self._measured.update({h: tuple(float(v) for v in self.head_xyz(h))
                                   for h in self.heads if h in self.ext})
            return None
        if to_all:
            return None
        forced = EXT_ERROR if nak else (b"%d" % error if error is not None else None)
        if name == "ext":
            code = forced or (OK if head in self.held else EXT_ERROR)
            if code == OK:
                self.ext.add(head)
                self._measured.pop(head, None)
            return frame(body[:2] + b"401" + code + b"10")
        if name not in READINGS:
            return frame(body[:4] + b"1" + UNKNOWN + b"10")
        return self._reading(body, name, forced)

    def _reading(self, body: bytes, name: str, forced: bytes | None) -> bytes:
        head = int(body[:2])
        if head not in self.ext or head not in self._measured:  # no EXT, or no trigger since
            return frame(body[:4] + b"1" + (forced or EXT_ERROR) + b"10"
                         + encode_value(0.0) * 3)
        X, Y, Z = self._measured[head]
        code = forced or (b"6" if Y < MIN_LX else b"5" if max(X, Y, Z) > MAX_LX else OK)
        if name == "xyz":
            values = (X, Y, Z)
        elif name == "evxy":
            total = X + Y + Z
            values = (Y, X / total, Y / total) if total > 0 else (Y, 0.0, 0.0)
        elif name == "evuv":
            denominator = X + 15 * Y + 3 * Z
            values = (Y, 4 * X / denominator, 9 * Y / denominator) if denominator else (Y, 0, 0)
        elif name == "evtcp":
            tcp = XYZ_to_Ev_TCP_duv(X, Y, Z)
            if tcp is None:
                code, values = (code if code != OK else b"7"), (Y, 0.0, 0.0)
            else:
                values = tcp
        else:
            values = XYZ_to_Ev_dominant_purity(X, Y, Z)
        if code == b"5":
            values = (0.0, 0.0, 0.0)
        encoded = b"".join(encode_value(v) for v in values)
        # offset 6, undocumented ("1" in the verified example), carries the emulator's mark
        return frame(body[:4] + b"1" + code + EMULATOR_STATUS.encode() + b"0" + encoded)

    def serve(self, preload_colour: bool = True) -> PtyServer:
        """Start serving on a new pty; the driver opens the returned server's ``port``.

        The colour maths of commands 08 and 15 (colour-science) is loaded first (once a
        process), so that no reply waits for an import; with ``preload_colour=False``
        (``rig emulate meter``, which must start without colour-science) it is loaded at
        the first 08 or 15 request instead (about a second; our driver sends neither).
        """
        if preload_colour:
            XYZ_to_Ev_TCP_duv(109.85, 100.0, 35.58)
            XYZ_to_Ev_dominant_purity(109.85, 100.0, 35.58)
        return PtyServer(self, baudrate=BAUDRATE)
