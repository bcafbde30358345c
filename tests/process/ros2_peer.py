"""An independent DDS peer of the ROS 2 node (tests/process/ros2.rs): Eclipse Cyclone DDS
(the `cyclonedds` package), with the ROS 2 message types declared here as IDL structs
under their DDS names (`geometry_msgs::msg::dds_::PoseArray_`, topic `rt/<ns>/chain`).

It subscribes first, then runs the command after `--` (a `wavechain ... --ros2`) and
takes samples until that command has exited and nothing came for a second, or until
the deadline. One JSON line per sample on stdout: the topic, the stamp, and the poses'
positions as the bits of each float64 (so the test compares them bit for bit); the
command's exit code last.

With `--serve-circle RADIUS POINTS` (a `wavechain run --ros2 --serve`), it also drives
the served chain on `rt/<ns>/target` (`nav_msgs::msg::dds_::Path_`): once leg 0 has
arrived (its INFO on /rosout) it publishes a malformed Path (1 pose) and waits for its
ERROR, then a circle of RADIUS in the xy plane sampled at POINTS points, waits for its
leg's arrival, holds 1.5 s (the leg's error window, arrival + 2/c, is 1 s at c = 2)
and sends the command SIGINT. A line `{"topic": "served", ...}` has the wall clock
from publishing the circle to its arrival's INFO.

usage: ros2_peer.py DOMAIN_ID NAMESPACE DEADLINE_SECS [--serve-circle R N] -- COMMAND...
"""

import json
import math
import signal
import struct
import subprocess
import sys
import time
from dataclasses import dataclass

from cyclonedds.core import Policy, Qos
from cyclonedds.domain import DomainParticipant
from cyclonedds.pub import DataWriter
from cyclonedds.idl import IdlStruct
from cyclonedds.idl.annotations import final
from cyclonedds.idl.types import float32, float64, int32, sequence, uint8, uint32
from cyclonedds.sub import DataReader, InvalidSample
from cyclonedds.topic import Topic
from cyclonedds.util import duration


@dataclass
@final
class Time(IdlStruct, typename="builtin_interfaces::msg::dds_::Time_"):
    sec: int32
    nanosec: uint32


@dataclass
@final
class Header(IdlStruct, typename="std_msgs::msg::dds_::Header_"):
    stamp: Time
    frame_id: str


@dataclass
@final
class Point(IdlStruct, typename="geometry_msgs::msg::dds_::Point_"):
    x: float64
    y: float64
    z: float64


@dataclass
@final
class Quaternion(IdlStruct, typename="geometry_msgs::msg::dds_::Quaternion_"):
    x: float64
    y: float64
    z: float64
    w: float64


@dataclass
@final
class Pose(IdlStruct, typename="geometry_msgs::msg::dds_::Pose_"):
    position: Point
    orientation: Quaternion


@dataclass
@final
class PoseArray(IdlStruct, typename="geometry_msgs::msg::dds_::PoseArray_"):
    header: Header
    poses: sequence[Pose]


@dataclass
@final
class PoseStamped(IdlStruct, typename="geometry_msgs::msg::dds_::PoseStamped_"):
    header: Header
    pose: Pose


@dataclass
@final
class Path(IdlStruct, typename="nav_msgs::msg::dds_::Path_"):
    header: Header
    poses: sequence[PoseStamped]


def path_of(points):
    ident = Quaternion(0.0, 0.0, 0.0, 1.0)
    poses = [PoseStamped(Header(Time(0, 0), ""), Pose(Point(x, y, z), ident)) for (x, y, z) in points]
    return Path(Header(Time(0, 0), "world"), poses)


class Server:
    """The `--serve-circle` driver: one step at a time, as the /rosout records come."""

    def __init__(self, dp, prefix, radius, n):
        qos = Qos(Policy.Reliability.Reliable(duration(seconds=1)), Policy.History.KeepLast(10))
        self.writer = DataWriter(dp, Topic(dp, f"rt{prefix}/target", Path), qos=qos)
        self.circle = [
            (radius * math.cos(2 * math.pi * i / (n - 1)), radius * math.sin(2 * math.pi * i / (n - 1)), 0.0)
            for i in range(n)
        ]
        self.state = "wait-leg0"
        self.sent_at = None
        self.hold_until = None

    def on_log(self, level, msg):
        if self.state == "wait-leg0" and msg.startswith("leg 0 arrived"):
            self.state = "wait-match"
        elif self.state == "wait-refusal" and level == 40 and msg.startswith("target refused"):
            self.writer.write(path_of(self.circle))
            self.sent_at = time.monotonic()
            self.state = "wait-leg1"
        elif self.state == "wait-leg1" and msg.startswith("leg 1 arrived"):
            wall = time.monotonic() - self.sent_at
            print(json.dumps({"topic": "served", "wall_secs": wall}), flush=True)
            self.hold_until = time.monotonic() + 1.5
            self.state = "hold"

    def tick(self, proc):
        if self.state == "wait-match" and self.writer.get_matched_subscriptions():
            # The malformed one first: a single pose.
            self.writer.write(path_of([(0.5, 0.5, 0.0)]))
            self.state = "wait-refusal"
        elif self.state == "hold" and time.monotonic() >= self.hold_until:
            proc.send_signal(signal.SIGINT)
            self.state = "done"


@dataclass
@final
class MultiArrayDimension(IdlStruct, typename="std_msgs::msg::dds_::MultiArrayDimension_"):
    label: str
    size: uint32
    stride: uint32


@dataclass
@final
class MultiArrayLayout(IdlStruct, typename="std_msgs::msg::dds_::MultiArrayLayout_"):
    dim: sequence[MultiArrayDimension]
    data_offset: uint32


@dataclass
@final
class Float64MultiArray(IdlStruct, typename="std_msgs::msg::dds_::Float64MultiArray_"):
    layout: MultiArrayLayout
    data: sequence[float64]


@dataclass
@final
class Clock(IdlStruct, typename="rosgraph_msgs::msg::dds_::Clock_"):
    clock: Time


@dataclass
@final
class ColorRGBA(IdlStruct, typename="std_msgs::msg::dds_::ColorRGBA_"):
    r: float32
    g: float32
    b: float32
    a: float32


@dataclass
@final
class Duration(IdlStruct, typename="builtin_interfaces::msg::dds_::Duration_"):
    sec: int32
    nanosec: uint32


@dataclass
@final
class CompressedImage(IdlStruct, typename="sensor_msgs::msg::dds_::CompressedImage_"):
    header: Header
    format: str
    data: sequence[uint8]


@dataclass
@final
class UVCoordinate(IdlStruct, typename="visualization_msgs::msg::dds_::UVCoordinate_"):
    u: float32
    v: float32


@dataclass
@final
class MeshFile(IdlStruct, typename="visualization_msgs::msg::dds_::MeshFile_"):
    filename: str
    data: sequence[uint8]


@dataclass
@final
class Marker(IdlStruct, typename="visualization_msgs::msg::dds_::Marker_"):
    header: Header
    ns: str
    id: int32
    type: int32
    action: int32
    pose: Pose
    scale: Point
    color: ColorRGBA
    lifetime: Duration
    frame_locked: bool
    points: sequence[Point]
    colors: sequence[ColorRGBA]
    texture_resource: str
    texture: CompressedImage
    uv_coordinates: sequence[UVCoordinate]
    text: str
    mesh_resource: str
    mesh_file: MeshFile
    mesh_use_embedded_materials: bool


@dataclass
@final
class MarkerArray(IdlStruct, typename="visualization_msgs::msg::dds_::MarkerArray_"):
    markers: sequence[Marker]


@dataclass
@final
class Log(IdlStruct, typename="rcl_interfaces::msg::dds_::Log_"):
    stamp: Time
    level: uint8
    name: str
    msg: str
    file: str
    function: str
    line: uint32


def bits(x):
    return struct.unpack("<Q", struct.pack("<d", x))[0]


def stamp(t):
    return [t.sec, t.nanosec]


def main():
    sep = sys.argv.index("--")
    domain, ns, deadline_secs = int(sys.argv[1]), sys.argv[2], float(sys.argv[3])
    command = sys.argv[sep + 1 :]
    opts = sys.argv[4:sep]
    prefix = "" if ns == "/" else ns
    dp = DomainParticipant(domain)
    qos = Qos(Policy.Reliability.Reliable(duration(seconds=1)), Policy.History.KeepLast(1000))
    readers = {
        "chain": DataReader(dp, Topic(dp, f"rt{prefix}/chain", PoseArray), qos=qos),
        "error": DataReader(dp, Topic(dp, f"rt{prefix}/error", Float64MultiArray), qos=qos),
        "markers": DataReader(dp, Topic(dp, f"rt{prefix}/markers", MarkerArray), qos=qos),
        "clock": DataReader(dp, Topic(dp, "rt/clock", Clock), qos=qos),
        "rosout": DataReader(dp, Topic(dp, "rt/rosout", Log), qos=qos),
    }

    server = None
    if opts[:1] == ["--serve-circle"]:
        server = Server(dp, prefix, float(opts[1]), int(opts[2]))

    def emit(topic, s):
        if topic == "chain":
            rec = {
                "stamp": stamp(s.header.stamp),
                "frame_id": s.header.frame_id,
                "positions": [[bits(p.position.x), bits(p.position.y), bits(p.position.z)] for p in s.poses],
                "identity": all(
                    (p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w) == (0.0, 0.0, 0.0, 1.0)
                    for p in s.poses
                ),
            }
        elif topic == "error":
            rec = {"labels": [d.label for d in s.layout.dim], "sizes": [d.size for d in s.layout.dim], "data": [bits(x) for x in s.data]}
        elif topic == "markers":
            rec = {
                "markers": [
                    {"id": m.id, "type": m.type, "frame_id": m.header.frame_id, "stamp": stamp(m.header.stamp), "points": len(m.points), "color": [m.color.r, m.color.g, m.color.b, m.color.a]}
                    for m in s.markers
                ]
            }
        elif topic == "clock":
            rec = {"stamp": stamp(s.clock)}
        else:
            rec = {"stamp": stamp(s.stamp), "level": s.level, "name": s.name, "msg": s.msg}
            if server is not None:
                server.on_log(s.level, s.msg)
        rec["topic"] = topic
        print(json.dumps(rec), flush=True)

    # The command's own output goes to stderr: stdout is the samples'.
    proc = subprocess.Popen(command, stdin=subprocess.DEVNULL, stdout=sys.stderr)
    deadline = time.monotonic() + deadline_secs
    quiet_since = None
    while time.monotonic() < deadline:
        got = False
        for topic, r in readers.items():
            for s in r.take(N=100):
                got = True
                # A writer leaving shows as a sample without data.
                if not isinstance(s, InvalidSample):
                    emit(topic, s)
        if server is not None and proc.poll() is None:
            server.tick(proc)
        if proc.poll() is not None:
            if got:
                quiet_since = None
            elif quiet_since is None:
                quiet_since = time.monotonic()
            elif time.monotonic() - quiet_since > 1.0:
                break
        if not got:
            time.sleep(0.005)
    if proc.poll() is None:
        proc.kill()
        proc.wait()
        print(json.dumps({"topic": "exit", "code": None, "why": "deadline"}), flush=True)
        return 1
    print(json.dumps({"topic": "exit", "code": proc.returncode, "pid": proc.pid}), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
