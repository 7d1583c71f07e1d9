"""Figure `floor`: the transport floor, a bare rclpy chain with the graph's per-tick pattern.

Same topics, message types, QoS (mbc_plant.rig_topics), rates and lock-step flow control as
the graph (docs/ARCHITECTURE.md), no physics and no recording:

- server: per tick /clock, /mbc/speed_command and /mbc/reference, never more than `window`
  ticks ahead of the analyzer's last reported tick;
- plant: per command /mbc/joint_states and /mbc/sensor_truth;
- glink: per truth tick k, the samples it completes at 617 Hz (617 of 1000 ticks) on
  /glink/imu, /glink/imu_filtered and /glink/time_reference; /glink/progress every M ticks;
- analyzer: subscribes every recorded topic raw (as the analyzer does, to record bytes) and
  reports /mbc/analyzer/progress every M ticks and at the last tick.

µs per tick = wall time from the first published tick to the last progress report / ticks.
"""

from __future__ import annotations

import argparse
import json
import time
from typing import Any

import rclpy
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from geometry_msgs.msg import AccelStamped, Vector3Stamped
from rclpy.context import Context
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, JointState, TimeReference

from benchmarks._common import BenchmarkError, make_executor
from mbc_plant import rig_topics as rt
from mbc_plant.ros_domain import DomainClaim, claim_domain_id

SAMPLE_RATE_HZ = 617
CONTROL_RATE_HZ = 1000


def _samples_through(k: int) -> int:
    """Samples the G-Link has completed once tick k has arrived: sample j (at j/f_s) needs
    tick floor(j·f_c/f_s) + 1 ≤ k, i.e. j < k·f_s/f_c."""
    return 0 if k < 1 else -(-k * SAMPLE_RATE_HZ // CONTROL_RATE_HZ)


def _stamp(msg_stamp: Any, k: int) -> None:
    ns = k * 1_000_000_000 // CONTROL_RATE_HZ
    msg_stamp.sec, msg_stamp.nanosec = divmod(ns, 1_000_000_000)


class _Chain:
    """The four bare nodes and their counters."""

    def __init__(self, context: Context, *, n_ticks: int, window: int,
                 progress_every: int) -> None:
        self.n_ticks, self.window, self.progress_every = n_ticks, window, progress_every
        stream = rt.stream_qos()
        event = rt.event_qos()
        self.nodes = [Node(name, context=context) for name in
                      ("bench_server", "bench_plant", "bench_glink", "bench_analyzer")]
        server, plant, glink, analyzer = self.nodes
        # server
        self.clock_pub = server.create_publisher(Clock, rt.CLOCK, stream)
        self.command_pub = server.create_publisher(Vector3Stamped, rt.SPEED_COMMAND, stream)
        self.reference_pub = server.create_publisher(JointState, rt.REFERENCE, stream)
        server.create_subscription(DiagnosticStatus, rt.ANALYZER_PROGRESS, self._on_progress,
                                   event)
        self.clock, self.command, self.reference = Clock(), Vector3Stamped(), JointState()
        self.command.header.frame_id = rt.COMMAND_FRAME
        self.reference.name = [rt.JOINT_NAME]
        self.next_tick, self.acked_tick = 0, -1
        # plant
        self.joint_pub = plant.create_publisher(JointState, rt.JOINT_STATES, stream)
        self.truth_pub = plant.create_publisher(AccelStamped, rt.SENSOR_TRUTH, stream)
        plant.create_subscription(Vector3Stamped, rt.SPEED_COMMAND, self._on_command, stream)
        self.joint, self.truth = JointState(), AccelStamped()
        self.joint.name = [rt.JOINT_NAME]
        self.truth.header.frame_id = rt.GLINK_FRAME
        # glink
        self.imu_pub = glink.create_publisher(Imu, rt.GLINK_IMU, stream)
        self.filtered_pub = glink.create_publisher(Imu, rt.GLINK_IMU_FILTERED, stream)
        self.timeref_pub = glink.create_publisher(TimeReference, rt.GLINK_TIME_REFERENCE,
                                                  stream)
        self.glink_progress_pub = glink.create_publisher(DiagnosticStatus, rt.GLINK_PROGRESS,
                                                         event)
        glink.create_subscription(AccelStamped, rt.SENSOR_TRUTH, self._on_truth, stream)
        self.imu, self.timeref = Imu(), TimeReference()
        self.imu.header.frame_id = rt.GLINK_FRAME
        self.timeref.source = rt.TIME_REFERENCE_SOURCE
        self.samples_sent = 0
        # analyzer
        self.counts = {name: 0 for name in (
            rt.CLOCK, rt.SPEED_COMMAND, rt.REFERENCE, rt.JOINT_STATES, rt.SENSOR_TRUTH,
            rt.GLINK_IMU, rt.GLINK_IMU_FILTERED, rt.GLINK_TIME_REFERENCE, rt.GLINK_PROGRESS)}
        types = {rt.CLOCK: Clock, rt.SPEED_COMMAND: Vector3Stamped, rt.REFERENCE: JointState,
                 rt.JOINT_STATES: JointState, rt.SENSOR_TRUTH: AccelStamped,
                 rt.GLINK_IMU: Imu, rt.GLINK_IMU_FILTERED: Imu,
                 rt.GLINK_TIME_REFERENCE: TimeReference, rt.GLINK_PROGRESS: DiagnosticStatus}
        for name, msg_type in types.items():
            qos = event if name == rt.GLINK_PROGRESS else stream
            analyzer.create_subscription(msg_type, name, self._counter(name), qos, raw=True)
        self.progress_pub = analyzer.create_publisher(DiagnosticStatus, rt.ANALYZER_PROGRESS,
                                                      event)
        self.reported = -1
        self.done = False

    # server ----------------------------------------------------------------------------
    def pump(self) -> None:
        limit = min(self.n_ticks, self.acked_tick + 1 + self.window)
        clock_stamp, command_stamp = self.clock.clock, self.command.header.stamp
        reference_stamp = self.reference.header.stamp
        for k in range(self.next_tick, limit):
            ns = k * 1_000_000_000 // CONTROL_RATE_HZ
            sec, nanosec = divmod(ns, 1_000_000_000)
            clock_stamp.sec = command_stamp.sec = reference_stamp.sec = sec
            clock_stamp.nanosec = command_stamp.nanosec = reference_stamp.nanosec = nanosec
            self.clock_pub.publish(self.clock)
            self.command.vector.x = 0.0
            self.command.vector.y = 2048.0
            self.command.vector.z = float(k)
            self.command_pub.publish(self.command)
            self.reference.position = [0.0]
            self.reference.velocity = [0.0]
            self.reference_pub.publish(self.reference)
        self.next_tick = max(self.next_tick, limit)

    def _on_progress(self, msg: DiagnosticStatus) -> None:
        tick = int(msg.values[0].value)
        if tick > self.acked_tick:
            self.acked_tick = tick
            if tick == self.n_ticks - 1:
                self.done = True
            else:
                self.pump()

    # plant -----------------------------------------------------------------------------
    def _on_command(self, msg: Vector3Stamped) -> None:
        self.joint.header.stamp = self.truth.header.stamp = msg.header.stamp
        self.joint.position = [0.0]
        self.joint.velocity = [0.0]
        self.joint.effort = [0.0]
        self.joint_pub.publish(self.joint)
        self.truth.accel.linear.z = 9.80665
        self.truth.accel.angular.z = msg.vector.z  # carries k to the glink
        self.truth_pub.publish(self.truth)

    # glink -----------------------------------------------------------------------------
    def _on_truth(self, msg: AccelStamped) -> None:
        k = int(msg.accel.angular.z)
        for j in range(self.samples_sent, _samples_through(k)):
            _stamp(self.imu.header.stamp, 0)
            self.imu.header.stamp.nanosec = j * 1_000_000_000 // SAMPLE_RATE_HZ % 1_000_000_000
            self.imu.linear_acceleration.z = 9.80665
            self.imu_pub.publish(self.imu)
            self.filtered_pub.publish(self.imu)
            self.timeref.header.stamp = self.imu.header.stamp
            self.timeref_pub.publish(self.timeref)
        self.samples_sent = max(self.samples_sent, _samples_through(k))
        if (k + 1) % self.progress_every == 0 or k == self.n_ticks - 1:
            self.glink_progress_pub.publish(DiagnosticStatus(
                name="glink", values=[KeyValue(key="tick", value=str(k))]))

    # analyzer --------------------------------------------------------------------------
    def _counter(self, name: str) -> Any:
        counts = self.counts

        def count(_data: bytes) -> None:
            counts[name] += 1
            if name == rt.SENSOR_TRUTH or name == rt.GLINK_TIME_REFERENCE:
                self._maybe_report()
        return count

    def _maybe_report(self) -> None:
        c = self.counts
        tick = min(c[rt.CLOCK], c[rt.SPEED_COMMAND], c[rt.REFERENCE], c[rt.JOINT_STATES],
                   c[rt.SENSOR_TRUTH]) - 1
        if tick < 0 or c[rt.GLINK_TIME_REFERENCE] < _samples_through(tick):
            return
        due = (tick + 1) % self.progress_every == 0 or tick == self.n_ticks - 1
        if due and tick > self.reported:
            self.reported = tick
            self.progress_pub.publish(DiagnosticStatus(
                name="analyzer", values=[KeyValue(key="tick", value=str(tick))]))

    def matched(self) -> bool:
        pubs = (self.clock_pub, self.command_pub, self.reference_pub, self.joint_pub,
                self.truth_pub, self.imu_pub, self.filtered_pub, self.timeref_pub,
                self.progress_pub, self.glink_progress_pub)
        return all(p.get_subscription_count() > 0 for p in pubs)


def run(*, n_ticks: int = 20_000, executor: str = "events", window: int = rt.DEFAULT_WINDOW_TICKS,
        progress_every: int = rt.DEFAULT_PROGRESS_EVERY_TICKS, domain_id: int | None = None,
        timeout_s: float = 120.0) -> dict[str, Any]:
    """µs per tick of the bare chain over n_ticks on the given executor."""
    claim: DomainClaim | None = None
    if domain_id is None:
        claim = claim_domain_id()
        domain_id = claim.domain_id
    context = Context()
    rclpy.init(args=[], context=context, domain_id=domain_id,
               signal_handler_options=SignalHandlerOptions.NO)
    try:
        chain = _Chain(context, n_ticks=n_ticks, window=window, progress_every=progress_every)
        ex = make_executor(executor, context)
        for node in chain.nodes:
            ex.add_node(node)
        deadline = time.monotonic() + timeout_s
        while not chain.matched():
            ex.spin_once(timeout_sec=0.01)
            if time.monotonic() > deadline:
                raise BenchmarkError("the floor chain's publishers never matched")
        start = time.perf_counter()
        chain.pump()
        while not chain.done:
            ex.spin_once(timeout_sec=0.1)
            if time.monotonic() > deadline:
                raise BenchmarkError(f"the floor chain stalled at tick {chain.acked_tick} "
                                     f"of {n_ticks}; counts {chain.counts}")
        wall_s = time.perf_counter() - start
        ex.shutdown()
        for node in chain.nodes:
            node.destroy_node()
        return {"executor": executor, "ticks": n_ticks, "wall_s": wall_s,
                "us_per_tick": wall_s / n_ticks * 1e6,
                "samples": chain.samples_sent, "window": window,
                "progress_every": progress_every}
    finally:
        context.try_shutdown()
        if claim is not None:
            claim.release()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--ticks", type=int, default=20_000)
    parser.add_argument("--executor", choices=("events", "single"), default="events")
    parser.add_argument("--domain-id", type=int, default=None)
    args = parser.parse_args()
    print(json.dumps(run(n_ticks=args.ticks, executor=args.executor,
                         domain_id=args.domain_id)))


if __name__ == "__main__":
    main()
