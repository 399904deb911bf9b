"""The flight-controller test bench: a FlightController on two links over a real MAVLink codec, with a recording
``send`` and a fake wall clock (real World and Navigator, no sockets). The ``bench`` fixture is in conftest.py."""

from __future__ import annotations

from hypothesis import strategies as st
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sim.config import load_config
from sim.flight_controller import FlightController
from sim.modes import Mode
from sim.navigator import Navigator
from sim.params import ParamStore
from sim.world import World

M = mavlink
CUSTOM = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
GCS = (255, M.MAV_COMP_ID_MISSIONPLANNER)
DT = 0.02


class FakeWall:
    def __init__(self) -> None:
        self.now = 1000.0

    def __call__(self) -> float:
        return self.now


class Bench:
    """A flight controller on two links with a recording ``send`` and a fake wall clock."""

    def __init__(
        self, tmp_path, speedup: float = 1.0, truth_hz: float = 0.0, config: tuple[str, ...] = (), **params: float
    ) -> None:
        self.wall = FakeWall()
        self.speedup = speedup
        self.sent: list[tuple[int | None, mavlink.MAVLink_message]] = []
        self.params = ParamStore(tmp_path / "params.json" if tmp_path is not None else None)
        for name, value in params.items():
            self.params.set(name, value)
        world = World(load_config(overrides=config))
        self.fc = FlightController(
            world, Navigator(world.frame), self.params, send=lambda link, msg: self.sent.append((link, msg)),
            link_count=2, wall=self.wall, boot_unix_s=1.7e9, truth_hz=truth_hz,
        )  # fmt: skip
        self._codecs: dict[tuple[int, int], mavlink.MAVLink] = {}
        self._parser = mavlink.MAVLink(None)

    def deliver(self, msg: mavlink.MAVLink_message, src: tuple[int, int] = GCS, link: int = 0) -> None:
        """Encode ``msg`` as ``src`` would, decode it as the vehicle does, hand it to the flight controller."""
        codec = self._codecs.setdefault(src, mavlink.MAVLink(None, srcSystem=src[0], srcComponent=src[1]))
        decoded = self._parser.parse_buffer(msg.pack(codec))
        assert decoded and len(decoded) == 1
        self.fc.handle(link, decoded[0])

    def command(self, command: int, *params: float, src=GCS, link: int = 0) -> mavlink.MAVLink_message:
        p = list(params) + [0.0] * (7 - len(params))
        mark = len(self.sent)
        self.deliver(M.MAVLink_command_long_message(1, 1, command, 0, *p), src, link)
        acks = [(lk, m) for lk, m in self.sent[mark:] if m.get_type() == "COMMAND_ACK"]
        assert len(acks) == 1, f"expected one COMMAND_ACK, got {acks}"
        assert acks[0][0] == link, "the ACK goes back on the link the command came in on"
        return acks[0][1]

    def of_type(self, msg_type: str, since: int = 0) -> list[mavlink.MAVLink_message]:
        return [m for _link, m in self.sent[since:] if m.get_type() == msg_type]

    def texts(self, since: int = 0) -> list[str]:
        """STATUSTEXTs, long ones joined from their MAVLink 2 chunks (same ``id``)."""
        texts: list[str] = []
        last_id = 0
        for m in self.of_type("STATUSTEXT", since):
            if m.id and m.id == last_id and m.chunk_seq > 0:
                texts[-1] += m.text
            else:
                texts.append(m.text)
            last_id = m.id
        return texts

    def run(self, seconds: float) -> None:
        """Step the simulation; the fake wall clock advances ``1 / speedup`` as fast."""
        for _ in range(int(round(seconds / DT))):
            self.wall.now += DT / self.speedup
            self.fc.step(DT)
            self.fc.send_telemetry()
            self.fc.tick()

    def arm(self, mode: Mode) -> None:
        assert self.command(M.MAV_CMD_DO_SET_MODE, CUSTOM, mode).result == M.MAV_RESULT_ACCEPTED
        assert self.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == M.MAV_RESULT_ACCEPTED



def param_set(bench: Bench, name: str, value: float) -> None:
    bench.deliver(M.MAVLink_param_set_message(1, 1, name.encode(), value, M.MAV_PARAM_TYPE_REAL32))


ANY_FLOAT = st.floats(allow_nan=True, allow_infinity=True, width=32)
