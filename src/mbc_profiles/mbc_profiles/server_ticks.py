"""The profile server's three per-tick streams, published as CDR bytes.

Tick k of a trial is ``/clock`` (t_k), ``/mbc/speed_command`` (Vector3Stamped, frame
"myrio_ao0": x = quantised volts, y = DAC code, z = k) and ``/mbc/reference`` (JointState:
θ_ref, ω_ref of the ideal profile), all stamped t_k = mbc_plant.sim_time.tick_ns and encoded
by mbc_plant.rig_cdr_encoders (rclpy's bytes, padding zeroed). The server node
(mbc_profiles.server_node) creates the publishers and decides how many ticks flow control
allows; this class writes them.

A trial's command is known when it starts (mbc_profiles.core.command.command_batch), so its
ticks are encoded in blocks of :data:`ENCODE_BLOCK_TICKS`, one ``encode_many`` per topic and
block, as the pumps of ≈ M ticks reach them: an encode_many costs ≈ 4–7 µs before its first
message, three of them per pump ≈ 0.3–0.4 µs per tick at M = 50 (the per-message work, ≈ 0.2
µs per tick, is the same either way). A block, not the whole trial: the encoded messages
take ≈ 0.5 kB a tick, and a move's duration has no upper bound.
"""

from __future__ import annotations

from rclpy.publisher import Publisher

from mbc_plant import rig_topics as rt
from mbc_plant.rig_cdr_encoders import clock_encoder, joint_state_encoder, speed_command_encoder
from mbc_plant.ros_publish import raw_publishers
from mbc_plant.sim_time import StampArrays
from mbc_profiles.core.command import CommandBlock

ENCODE_BLOCK_TICKS = 1000
"""Ticks encoded at once (see the module docstring): ≈ 0.5 MB of messages held at a time."""


class TickPublisher:
    """``load(command, stamps)`` takes a trial's command; ``publish(start, stop)`` publishes
    ticks start … stop − 1 of it on the three tick topics, tick by tick, each its own message
    (encoded in blocks of ENCODE_BLOCK_TICKS ticks, one ``encode_many`` per topic)."""

    def __init__(self, *, clock: Publisher, command: Publisher, reference: Publisher) -> None:
        self._publishers = ((clock, rt.CLOCK), (command, rt.SPEED_COMMAND),
                            (reference, rt.REFERENCE))
        self._clock_encoder = clock_encoder()
        self._command_encoder = speed_command_encoder(frame_id=rt.COMMAND_FRAME)
        self._reference_encoder = joint_state_encoder(
            joint_name=rt.JOINT_NAME, fields=("position", "velocity"))
        self._command: CommandBlock | None = None
        self._stamps: StampArrays | None = None
        self._block_start = 0
        self._block: list[tuple[bytes, bytes, bytes]] = []
        """The encoded ticks block_start … block_start + len(block) − 1."""

    def load(self, command: CommandBlock, stamps: StampArrays) -> None:
        """The trial to publish: tick k is ``command``'s k-th (command.tick = 0 … n − 1),
        stamped (sec[k], nanosec[k]) of ``stamps`` (mbc_plant.sim_time.tick_stamps)."""
        self._command = command
        self._stamps = stamps
        self._block_start, self._block = 0, []

    @property
    def n_ticks(self) -> int:
        """Ticks of the loaded trial."""
        return 0 if self._command is None else len(self._command)

    def _encode(self, start: int) -> None:
        """Encode the block of ticks from ``start``."""
        command, stamps = self._command, self._stamps
        assert command is not None and stamps is not None
        ticks = slice(start, min(start + ENCODE_BLOCK_TICKS, len(command)))
        tick = command.tick[ticks]
        sec, nanosec = (s[tick] for s in stamps)
        clocks = self._clock_encoder.encode_many(sec, nanosec)
        commands = self._command_encoder.encode_many(sec, nanosec, command.volts_v[ticks],
                                                     command.dac_code[ticks], tick)
        references = self._reference_encoder.encode_many(sec, nanosec,
                                                         command.theta_rad[ticks],
                                                         command.omega_radps[ticks])
        self._block_start = start
        self._block = list(zip(clocks, commands, references, strict=True))

    def publish(self, start: int, stop: int) -> None:
        """Ticks start … stop − 1 of the loaded trial, each tick's clock, command and
        reference in this order."""
        if not 0 <= start <= stop <= self.n_ticks:
            raise IndexError(f"ticks {start} … {stop - 1} are not ticks of the loaded trial "
                             f"(0 … {self.n_ticks - 1})")
        # the hot loop of the whole graph
        with raw_publishers(*(publisher for publisher, _ in self._publishers)) as (
                publish_clock, publish_command, publish_reference):
            while start < stop:
                offset = start - self._block_start
                if not 0 <= offset < len(self._block):
                    self._encode(start)
                    offset = 0
                end = min(stop, self._block_start + len(self._block))
                for clock, command, reference in self._block[offset:offset + end - start]:
                    publish_clock(clock)  # tick by tick, the three topics in this order
                    publish_command(command)
                    publish_reference(reference)
                start = end

    def unmatched(self) -> list[str]:
        """Each tick topic with fewer matched subscriptions than rig_topics says it has."""
        out = []
        for publisher, name in self._publishers:
            spec = rt.topic_spec(name)
            have = publisher.get_subscription_count()
            if have < len(spec.subscribers):
                out.append(f"publisher {name} has {have} of {len(spec.subscribers)} matched "
                           f"subscriptions ({', '.join(spec.subscribers)})")
        return out
