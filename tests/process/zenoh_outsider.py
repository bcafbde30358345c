"""An independent zenoh peer knocking on a wavechain host (tests/process/hosts.rs).

It is zenoh's own Python binding (`eclipse-zenoh`, pinned by `.ci/run`), so no code of
wavechain's Rust stack is on this side. It connects to ENDPOINT with the given TLS files
(or none), then for SECS seconds: queries `wc/host/HOST/ctl` with a `hello` and a bogus
`assign`, and (with --spam) publishes garbage on the wavechain keys a run listens to
(link samples, statuses, control). It prints one JSON line:
`{"replies": N, "ok_replies": M, "alive": K}`: every reply to its queries (a host's
error reply counts), those that were not errors, and the host liveliness tokens it saw.

    python3 zenoh_outsider.py ENDPOINT HOST SECS [--ca F] [--cert F --key F] [--spam]

Exit 0 when it ran to the end, 3 when the package is missing, 4 on a surprise.
"""

import argparse
import json
import sys
import time

try:
    import zenoh
except ImportError as e:  # The test fails on this exit code: it never skips.
    print(f"zenoh_outsider.py: {e}: pip install eclipse-zenoh==1.10.2 (as .ci/run does)", file=sys.stderr)
    sys.exit(3)


def main():
    p = argparse.ArgumentParser()
    p.add_argument("endpoint")
    p.add_argument("host")
    p.add_argument("secs", type=float)
    p.add_argument("--ca")
    p.add_argument("--cert")
    p.add_argument("--key")
    p.add_argument("--spam", action="store_true")
    a = p.parse_args()

    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("scouting/gossip/enabled", "false")
    conf.insert_json5("connect/endpoints", json.dumps([a.endpoint]))
    tls = "transport/link/tls/"
    if a.ca:
        conf.insert_json5(tls + "root_ca_certificate", json.dumps(a.ca))
    if a.cert:
        conf.insert_json5(tls + "connect_certificate", json.dumps(a.cert))
        conf.insert_json5(tls + "connect_private_key", json.dumps(a.key))
        conf.insert_json5(tls + "enable_mtls", "true")
    conf.insert_json5(tls + "verify_name_on_connect", "false")

    replies = ok = alive = 0
    session = zenoh.open(conf)
    try:
        ctl = f"wc/host/{a.host}/ctl"
        hello = json.dumps({"request": "hello", "build": "outsider", "protocol": 0})
        assign = json.dumps({"request": "assign", "run": "outsider"})
        garbage = bytes(range(72))
        until = time.monotonic() + a.secs
        while True:
            for payload in (hello, assign):
                for r in session.get(ctl, payload=payload, timeout=1.0):
                    # zenoh's own "Timeout" error reply is not the host's.
                    if r.ok is None and r.err is not None and r.err.payload.to_string() == "Timeout":
                        continue
                    replies += 1
                    ok += r.ok is not None
            for r in session.liveliness().get("wc/host/*/alive", timeout=1.0):
                alive += r.ok is not None
            if a.spam:
                for _ in range(40):
                    session.put("wc/run/*/link/*/*", garbage)
                    session.put(f"wc/host/{a.host}/ctl", garbage)
                    session.put("wc/run/*/status/*", garbage)
            if time.monotonic() >= until:
                break
            time.sleep(0.05)
    finally:
        session.close()
    print(json.dumps({"replies": replies, "ok_replies": ok, "alive": alive}))


if __name__ == "__main__":
    try:
        main()
    except Exception as e:  # noqa: BLE001 - any surprise fails the test, named
        print(f"zenoh_outsider.py: {type(e).__name__}: {e}", file=sys.stderr)
        sys.exit(4)
