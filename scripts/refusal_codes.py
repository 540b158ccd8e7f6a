#!/usr/bin/env python3
"""A client written only from proto/apdl/v1/apdl.proto: it sends five commands a station
must refuse and acts on each refusal by its code, never its text.

    python3 -m venv .venv && .venv/bin/pip install protobuf grpcio-tools eclipse-zenoh
    apdl up &                                  # a station on tcp/127.0.0.1:7447
    .venv/bin/python scripts/refusal_codes.py [--endpoint tcp/127.0.0.1:7447] [--unit apdl-1]

Exits 0 when every command was refused with the code expected, 1 otherwise.
"""
import argparse
import json
import math
import pathlib
import sys
import tempfile

from grpc_tools import protoc
import zenoh

ROOT = pathlib.Path(__file__).resolve().parent.parent


def load_proto():
    out = tempfile.mkdtemp(prefix="apdl-proto-")
    proto = ROOT / "proto"
    assert protoc.main(["protoc", f"-I{proto}", f"--python_out={out}", str(proto / "apdl/v1/apdl.proto")]) == 0
    sys.path.insert(0, out)
    from apdl.v1 import apdl_pb2
    return apdl_pb2


def ask(session, key, payload):
    for reply in session.get(key, payload=payload, timeout=5.0):
        if reply.ok is not None:
            return reply.ok.payload.to_bytes()
        raise SystemExit(f"{key}: error reply {reply.err.payload.to_string()}")
    raise SystemExit(f"{key}: no reply (is a station running there?)")


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--endpoint", default="tcp/127.0.0.1:7447")
    p.add_argument("--unit", default="apdl-1")
    a = p.parse_args()
    pb = load_proto()
    conf = zenoh.Config.from_json5(json.dumps({"mode": "client", "connect": {"endpoints": [a.endpoint]}, "scouting": {"multicast": {"enabled": False}}}))
    try:
        session = zenoh.open(conf)
    except zenoh.ZError:
        raise SystemExit(f"nothing listens on {a.endpoint}: start a station (`apdl up`) or give --endpoint")
    cmd = lambda what: f"apdl/{a.unit}/cmd/{what}"

    def setpoint(**kind):
        return cmd("setpoint"), pb.Setpoint(**kind).SerializeToString()

    tries = [
        ("pitch beyond the travel", setpoint(angles=pb.Angles(azimuth_rad=0.0, pitch_rad=4.0)), pb.REFUSAL_OUT_OF_LIMITS),
        ("NaN azimuth", setpoint(angles=pb.Angles(azimuth_rad=math.nan, pitch_rad=0.5)), pb.REFUSAL_NOT_FINITE),
        ("a ship 3 m away", setpoint(target=pb.Target(east_m=3.0)), pb.REFUSAL_TARGET_TOO_NEAR),
        ("a mode that does not exist", (cmd("mode"), pb.ModeRequest(mode=9).SerializeToString()), pb.REFUSAL_INVALID_MODE),
        ("PD gains to an RNFTTSM station", (cmd("gains"), pb.Gains(pd=pb.PdGains(kp=pb.Axes(azimuth=400, pitch=400), kd=pb.Axes(azimuth=40, pitch=40))).SerializeToString()), pb.REFUSAL_WRONG_CONTROLLER),
    ]
    failed = 0
    for what, (key, payload), expected in tries:
        r = pb.CommandReply()
        r.ParseFromString(ask(session, key, payload))
        # What a program does with a refusal: switch on its value.
        if r.accepted:
            action = "ACCEPTED: nothing to do"
        elif r.refusal == pb.REFUSAL_OUT_OF_LIMITS:
            action = "clamp to the travel and ask again"
        elif r.refusal == pb.REFUSAL_NOT_FINITE:
            action = "drop the sample: a sensor gave NaN"
        elif r.refusal == pb.REFUSAL_TARGET_TOO_NEAR:
            action = "skip this ship: too near to aim at"
        elif r.refusal == pb.REFUSAL_INVALID_MODE:
            action = "a bug in this client: log it"
        elif r.refusal == pb.REFUSAL_WRONG_CONTROLLER:
            action = "fetch the station's controller and send its gains"
        else:
            action = f"unexpected {pb.Refusal.Name(r.refusal)}"
        ok = (not r.accepted) and r.refusal == expected
        failed += not ok
        print(f"{'ok ' if ok else 'BAD'} {what}: {pb.Refusal.Name(r.refusal)} -> {action}   ({r.error})")
    session.close()
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
