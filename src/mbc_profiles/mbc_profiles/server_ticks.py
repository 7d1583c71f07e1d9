"""The profile server's three per-tick streams, published as CDR bytes.

Tick k of a trial is ``/clock`` (t_k), ``/mbc/speed_command`` (Vector3Stamped, frame
"myrio_ao0": x = quantised volts, y = DAC code, z = k) and ``/mbc/reference`` (JointState:
θ_ref, ω_ref of the ideal profile), all stamped t_k = mbc_plant.sim_time.tick_ns and encoded
by mbc_plant.rig_cdr_encoders (rclpy's bytes, padding zeroed). The server node
(mbc_profiles.server_node) creates the publishers and decides how many ticks flow control
allows; this class writes them.
"""

from __future__ import annotations

from rclpy.publisher import Publisher

from mbc_plant import rig_topics as rt
from mbc_plant.rig_cdr_encoders import clock_encoder, joint_state_encoder, speed_command_encoder
from mbc_plant.sim_time import StampArrays
from mbc_profiles.core.command import CommandBlock


class TickPublisher:
    """``publish(block, stamps)``: every tick of a CommandBlock on the three tick topics,
    each its own message (the block's messages encoded in one ``encode_many`` per topic)."""

    def __init__(self, *, clock: Publisher, command: Publisher, reference: Publisher) -> None:
        self._publishers = ((clock, rt.CLOCK), (command, rt.SPEED_COMMAND),
                            (reference, rt.REFERENCE))
        self._publish_clock = clock.publish
        self._publish_command = command.publish
        self._publish_reference = reference.publish
        self._clock_encoder = clock_encoder()
        self._command_encoder = speed_command_encoder(frame_id=rt.COMMAND_FRAME)
        self._reference_encoder = joint_state_encoder(
            joint_name=rt.JOINT_NAME, fields=("position", "velocity"))

    def publish(self, block: CommandBlock, stamps: StampArrays) -> None:
        """Ticks block.tick[0] … block.tick[-1], tick k stamped (sec[k], nanosec[k]) of
        ``stamps`` (mbc_plant.sim_time.tick_stamps)."""
        sec, nanosec = (s[block.tick] for s in stamps)
        clocks = self._clock_encoder.encode_many(sec, nanosec)
        commands = self._command_encoder.encode_many(sec, nanosec, block.volts_v,
                                                     block.dac_code, block.tick)
        references = self._reference_encoder.encode_many(sec, nanosec, block.theta_rad,
                                                         block.omega_radps)
        # the hot loop of the whole graph: bound methods held in locals
        publish_clock, publish_command = self._publish_clock, self._publish_command
        publish_reference = self._publish_reference
        for clock, command, reference in zip(clocks, commands, references, strict=True):
            publish_clock(clock)  # tick by tick, the three topics in this order
            publish_command(command)
            publish_reference(reference)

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
