"""An independent Foxglove WebSocket client for the live-view tests (tests/process/views.rs).

It speaks the protocol with the `websockets` package and decodes `/chain` with Foxglove's
own published protobuf schemas (`foxglove-schemas-protobuf`), so no code of wavechain's
Rust stack (the foxglove crate, tungstenite) is on the client side. `.ci/run` installs both.

    python3 live_client.py ws://HOST:PORT TIMEOUT_SECS

Subscribes to every advertised channel in one `subscribe` message, then prints one JSON
line per binary message data on stdout until the server closes the connection:
`{"topic", "log_time", "step"}` and, for `/chain`, `"positions"`: the robots' sphere
positions as the IEEE-754 bits of each coordinate (unsigned 64-bit integers, exact).
Exit 0 when the server closed the connection, 3 when a package is missing, 4 on a
timeout, 5 on a protocol surprise.
"""

import asyncio
import json
import struct
import sys

try:
    import websockets
    from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
except ImportError as e:  # The test fails on this exit code: it never skips.
    print(f"live_client.py: {e}: pip install websockets foxglove-schemas-protobuf (as .ci/run does)", file=sys.stderr)
    sys.exit(3)


def bits(x):
    return struct.unpack("<Q", struct.pack("<d", x))[0]


async def listen(url):
    topics = {}
    # No proxy from the environment (the server is on loopback); an unbounded receive
    # queue, so the client never holds the server's sends back.
    async with websockets.connect(
        url, subprotocols=["foxglove.sdk.v1"], max_size=None, max_queue=None, proxy=None
    ) as ws:
        if ws.subprotocol != "foxglove.sdk.v1":
            print(f"subprotocol not negotiated: {ws.subprotocol!r}", file=sys.stderr)
            sys.exit(5)
        subscribed = False
        try:
            async for msg in ws:
                if isinstance(msg, str):
                    op = json.loads(msg)
                    if op.get("op") == "advertise" and not subscribed:
                        subs = []
                        for i, ch in enumerate(op["channels"]):
                            topics[i + 1] = ch["topic"]
                            subs.append({"id": i + 1, "channelId": ch["id"]})
                        await ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
                        subscribed = True
                    continue
                # op 1: message data = op (u8), subscription id (u32 LE), log time (u64 LE), payload.
                if len(msg) < 13 or msg[0] != 1:
                    continue
                sub, log_time = struct.unpack_from("<IQ", msg, 1)
                payload = msg[13:]
                topic = topics.get(sub)
                line = {"topic": topic, "log_time": log_time}
                if topic == "/chain":
                    scene = SceneUpdate()
                    scene.ParseFromString(payload)
                    robots = [e for e in scene.entities if e.id == "robots"]
                    if len(robots) != 1:
                        print("a /chain message without one `robots` entity", file=sys.stderr)
                        sys.exit(5)
                    line["positions"] = [
                        [bits(s.pose.position.x), bits(s.pose.position.y), bits(s.pose.position.z)]
                        for s in robots[0].spheres
                    ]
                elif topic in ("/error", "/plan"):
                    line["step"] = json.loads(payload)["step"]
                print(json.dumps(line), flush=True)
        except websockets.ConnectionClosed:
            pass


def main():
    url, timeout = sys.argv[1], float(sys.argv[2])
    try:
        asyncio.run(asyncio.wait_for(listen(url), timeout))
    except asyncio.TimeoutError:
        print(f"live_client.py: the server did not close the connection within {timeout} s", file=sys.stderr)
        sys.exit(4)


if __name__ == "__main__":
    main()
