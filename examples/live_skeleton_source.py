"""A live skeleton source for PAD in plain zenoh + msgpack, without importing PAD.

Plays a UTKinect-Action3D joints file (one frame per line: id, then 20 × x y z) as
pad.SkeletonFrame v1 on pad/sensor/skeleton, positions only (arm_angles nil: PAD computes them).
Usage: python live_skeleton_source.py JOINTS_FILE [ENDPOINT] [FPS]
"""
import json, sys, time

import msgpack, numpy as np, zenoh

path = sys.argv[1]
endpoint = sys.argv[2] if len(sys.argv) > 2 else "tcp/127.0.0.1:7447"
fps = float(sys.argv[3]) if len(sys.argv) > 3 else 30.0
frames = np.loadtxt(path)[:, 1:].reshape(-1, 20, 3).astype("<f4")   # Kinect SDK v1 joint order

def array(a):  # PAD's array wire form
    return {"dtype": a.dtype.str, "shape": list(a.shape), "data": a.tobytes()}

conf = zenoh.Config()
conf.insert_json5("mode", '"peer"')
conf.insert_json5("scouting/multicast/enabled", "false")
conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
with zenoh.open(conf) as session:
    pub = session.declare_publisher("pad/sensor/skeleton", congestion_control=zenoh.CongestionControl.BLOCK)
    time.sleep(1.0)
    for seq, joints in enumerate(frames):
        now = time.time_ns()
        pub.put(msgpack.packb({"schema": "pad.SkeletonFrame", "v": 1, "src": "utkinect-file",
                               "seq": seq, "t_src": now, "t_pub": now, "joints": array(joints),
                               "tracked": array(np.ones(20, "|b1")), "arm_angles": None}))
        time.sleep(1.0 / fps)
    time.sleep(1.0)  # let the last frames leave before the session closes
