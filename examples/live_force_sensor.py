"""A live sensor for PAD in plain zenoh + msgpack, without importing PAD.

Publishes pad.ForceFrame v1 on pad/sensor/force at 100 Hz, as the README's "Writing a live sensor"
shows. Replace read_device() with your device. Usage: python live_force_sensor.py [ENDPOINT] [N]
"""
import json, sys, time

import msgpack, numpy as np, zenoh

def read_device(t):  # four fingertip forces [lbf], 0..1; stand-in for a real FlexiForce read-out
    return np.clip(0.5 + 0.4 * np.sin(t + np.arange(4)), 0, 1).astype("<f4")

def array(a):  # PAD's array wire form: little-endian dtype string, shape, raw bytes
    return {"dtype": a.dtype.str, "shape": list(a.shape), "data": a.tobytes()}

endpoint = sys.argv[1] if len(sys.argv) > 1 else "tcp/127.0.0.1:7447"
count = int(sys.argv[2]) if len(sys.argv) > 2 else 0
conf = zenoh.Config()
conf.insert_json5("mode", '"peer"')
conf.insert_json5("scouting/multicast/enabled", "false")
conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
with zenoh.open(conf) as session:
    pub = session.declare_publisher("pad/sensor/force", congestion_control=zenoh.CongestionControl.BLOCK)
    time.sleep(1.0)  # let subscribers be discovered (a PAD source waits for pad/control/started)
    seq = 0
    while count == 0 or seq < count:
        now = time.time_ns()
        pub.put(msgpack.packb({
            "schema": "pad.ForceFrame", "v": 1, "src": "my-flexiforce", "seq": seq,
            "t_src": now, "t_pub": time.time_ns(),
            "force": array(read_device(now / 1e9)), "valid": array(np.ones(4, "|b1"))}))
        seq += 1
        time.sleep(0.01)
