"""Decodes trajectory.ros2.mcap with Foxglove's readers (`mcap`, `mcap-ros2-support`),
independently of the writer (tests/process/ros2.rs). Prints the header (profile), then
one JSON line per message: topic, schema name and encodings, log time, and for a
PoseArray the positions as the bits of each float64; for a Log its level and text.

usage: ros2_bag.py FILE
"""

import json
import struct
import sys

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory


def bits(x):
    return struct.unpack("<Q", struct.pack("<d", x))[0]


def main():
    with open(sys.argv[1], "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        print(json.dumps({"profile": reader.get_header().profile}))
        for schema, channel, message, ros in reader.iter_decoded_messages():
            rec = {
                "topic": channel.topic,
                "schema": schema.name,
                "schema_encoding": schema.encoding,
                "message_encoding": channel.message_encoding,
                "log_time": message.log_time,
            }
            if schema.name == "geometry_msgs/msg/PoseArray":
                rec["frame_id"] = ros.header.frame_id
                rec["stamp"] = [ros.header.stamp.sec, ros.header.stamp.nanosec]
                rec["positions"] = [[bits(p.position.x), bits(p.position.y), bits(p.position.z)] for p in ros.poses]
                rec["identity"] = all(
                    (p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w) == (0.0, 0.0, 0.0, 1.0)
                    for p in ros.poses
                )
            elif schema.name == "rcl_interfaces/msg/Log":
                rec["level"] = ros.level
                rec["msg"] = ros.msg
            elif schema.name == "visualization_msgs/msg/MarkerArray":
                rec["markers"] = [[m.id, m.type, len(m.points)] for m in ros.markers]
            print(json.dumps(rec))


if __name__ == "__main__":
    main()
