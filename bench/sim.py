"""``pad bench sim``: how fast the simulated demonstrator and its body sensors run, headless.

Renders the six-step task (Table 5.4) for each of the ch. 4 subjects and observes it through the
Kinect, glove and force models; the baseline is the demonstration's own duration (real time), so
each figure is "× real time" measured in the same run.
"""
from __future__ import annotations

import json
import time

import numpy as np

from pad.provenance import environment


def main(args) -> int:
    from pad.cli import _console
    from pad.core.anthropometry import FINE_SUBJECTS
    from pad.sims import scenario as sc
    from pad.sims import sensors as M
    from rich.table import Table

    rows, demo_s, render_s, sensor_s, ik = [], 0.0, 0.0, 0.0, []
    for subject in FINE_SUBJECTS:
        t0 = time.perf_counter()
        tl = sc.render(sc.pad_task(), subject, seed=args.seed)
        t1 = time.perf_counter()
        rng = np.random.default_rng(args.seed)
        joints = sc.kinect_joints(tl)
        M.KinectModel().observe(joints[::5], M.camera_pose(), rng)
        M.GloveModel().observe(tl.fingers, tl.q_acting(), rng)
        M.ForceModel().observe(tl.force, rng)
        t2 = time.perf_counter()
        demo_s += tl.duration_s
        render_s += t1 - t0
        sensor_s += t2 - t1
        ik.append(tl.ik_residual)
        rows.append((subject.id, subject.height_cm, tl.duration_s, t1 - t0, t2 - t1,
                     float(np.percentile(tl.ik_residual, 95) * 1000)))
    ik_all = np.concatenate(ik) * 1000
    from pad.sims import rgbd
    frame_ms = {}
    for w, h in ((320, 240), (640, 480)):
        cam = rgbd.RGBDCamera(w, h)
        for k, name in enumerate(tl.objects):
            cam.add_object(name)
            cam.place(name, tl.obj_pos[-1, k])
        rng = np.random.default_rng(0)
        T = rgbd.scene_camera()
        cam.capture(T, rng)
        t0 = time.perf_counter()
        for _ in range(20):
            cam.capture(T, rng)
        frame_ms[f"{w}x{h}"] = (time.perf_counter() - t0) / 20 * 1000
        cam.close()
    res = {"demonstration_s": round(demo_s, 2), "render_s": round(render_s, 3),
           "sensors_s": round(sensor_s, 3),
           "x_realtime_total": round(demo_s / (render_s + sensor_s), 1),
           "x_realtime_sensors": round(demo_s / sensor_s, 1),
           "ik_palm_error_mm_p50": round(float(np.median(ik_all)), 3),
           "ik_palm_error_mm_p95": round(float(np.percentile(ik_all, 95)), 2),
           "ik_palm_error_mm_max": round(float(ik_all.max()), 1),
           "rgbd_frame_ms_320x240": round(frame_ms["320x240"], 1),
           "rgbd_frame_ms_640x480": round(frame_ms["640x480"], 1)}
    t = Table(title="pad bench sim: six-step task, ch. 4 subjects (baseline: real time)")
    for col in ("subject", "height (cm)", "demonstration (s)", "render (s)", "sensors (s)",
                "× real time", "IK palm error p95 (mm)"):
        t.add_column(col, justify="right")
    for sid, h, d, r, s, e in rows:
        t.add_row(sid, f"{h:g}", f"{d:.1f}", f"{r:.2f}", f"{s:.3f}", f"{d / (r + s):.1f}", f"{e:.2f}")
    _console().print(t)
    print(f"all: {res['x_realtime_total']}× real time (body sensors alone "
          f"{res['x_realtime_sensors']}×); IK palm error p50 {res['ik_palm_error_mm_p50']} mm, "
          f"p95 {res['ik_palm_error_mm_p95']} mm; RGB-D frame {res['rgbd_frame_ms_320x240']} ms at "
          f"320×240, {res['rgbd_frame_ms_640x480']} ms at 640×480 (render, noise, point cloud)")
    if args.json:
        print(json.dumps({**res, "environment": environment()}, sort_keys=True))
    return 0
